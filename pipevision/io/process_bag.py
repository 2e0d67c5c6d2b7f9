"""`pipevision process-bag`: bags in, one result row per stereo pair and a pose bag out.

For each input bag `<name>` (a ROS 1 .bag file or a ROS 2 folder) the output folder gets

    <name>.jsonl (or .csv)   one row per pair, written and flushed as it comes
    <name>_poses.bag or _poses/   PoseStamped + DiagnosticStatus (ROS 1, or ROS 2 mcap)
    <name>.summary.json      counts (pairs, unmatched, detected, ...) and the error, if any
    <name>_calib/            left.yaml / right.yaml from the bag's camera_info (without --calib)
    <name>.rrd               the rerun recording (with rerun=True)

A rerun resumes: rows already written are kept and their pairs are not decoded again; a bag whose
summary says it completed is skipped. Several bags run in parallel worker processes.
"""

from __future__ import annotations

import functools
import json
import multiprocessing as mp
import queue
import shutil
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

from pipevision.errors import BagFormatError, PipevisionError
from pipevision.io.bags import BagConfig, BagSource, imu_rotation
from pipevision.io.prefetch import prefetched
from pipevision.io.results import ResultsWriter, read_rows
from pipevision.vision.frame import Processor, as_processor

ProcessorFactory = Callable[[Path], Processor]  # calibration folder -> processor
T = TypeVar("T")


@dataclass(frozen=True)
class ProcessBagConfig:
    """What process-bag does besides running the pipeline."""

    out_dir: Path  # output folder (created)
    calib: Path | None = None  # calibration folder; None: from the bag's camera_info
    results_format: str = "jsonl"  # "jsonl" or "csv"
    resume: bool = True  # keep earlier rows and skip their pairs (False: start afresh)
    bag: BagConfig = field(default_factory=BagConfig)  # stamp tolerance, signal windows
    imu_frame: str = "vehicle"  # axes of the IMU: "cam", "vehicle" (FRD), "vehicle_flu"
    topics: tuple[tuple[str, str], ...] = ()  # explicit topics: (("left", "/cam/l/img"), ...)
    rerun: bool = False  # also write <name>.rrd


@dataclass(frozen=True)
class BagReport:
    """What happened to one bag."""

    bag: str
    rows: str  # the results file
    poses_bag: str | None  # the output bag (None if nothing could be read)
    pairs: int = 0  # stereo pairs matched in the bag
    processed: int = 0  # pairs run through the pipeline in this run
    skipped: int = 0  # pairs done in an earlier run
    detected: int = 0  # rows (all runs) with the pipe detected
    poses: int = 0  # rows with a full pose
    unmatched_left: int = 0  # images without a partner within the tolerance
    unmatched_right: int = 0
    seconds: float = 0.0
    complete: bool = False  # the whole bag was read
    error: str | None = None


def bag_name(bag: str | Path) -> str:
    """The output name of a bag: file stem (ROS 1) or folder name (ROS 2)."""
    p = Path(bag)
    return p.stem if p.suffix == ".bag" else p.name


def output_paths(bag: str | Path, cfg: ProcessBagConfig) -> dict[str, Path]:
    """The output files of one bag (see the module docstring)."""
    name, out = bag_name(bag), Path(cfg.out_dir)
    ros1 = Path(bag).suffix == ".bag"
    return {
        "rows": out / f"{name}.{cfg.results_format}",
        "poses": out / (f"{name}_poses.bag" if ros1 else f"{name}_poses"),
        "summary": out / f"{name}.summary.json",
        "calib": out / f"{name}_calib",
        "rrd": out / f"{name}.rrd",
    }


def pipeline_processor(calib_dir: Path, tracking: bool = True) -> Processor:
    """The pipeline's processor for a calibration folder, tracking the end pose over frames.

    `tracking` (default on for sequences): the edge lines are tracked between frames
    (`pipevision.vision.tracking`); False runs the full detection on every frame.
    """
    from pipevision.vision.pipeline import Pipeline, PipelineConfig
    from pipevision.vision.tracking import TrackingConfig

    cfg = PipelineConfig(track=True, tracking=TrackingConfig(enabled=tracking))
    return as_processor(Pipeline.from_calib(calib_dir, cfg))


def load_factory(spec: str | None, tracking: bool = True) -> ProcessorFactory:
    """The processor factory named by "module:function" (None: `pipeline_processor`).

    The function takes the calibration folder and returns a processor; a module-level function
    can be sent to worker processes. `tracking` goes to `pipeline_processor` (the
    `--no-tracking` flag of process-bag and stream sets it False).
    """
    if spec is None:
        if tracking:
            return pipeline_processor
        return functools.partial(pipeline_processor, tracking=False)
    module, _, name = spec.partition(":")
    if not module or not name:
        raise PipevisionError(f"--processor {spec!r}: expected MODULE:FUNCTION")
    import importlib

    try:
        return getattr(importlib.import_module(module), name)
    except (ImportError, AttributeError) as err:
        raise PipevisionError(f"--processor {spec!r}: cannot import it ({err})") from err


def _calibration(source: BagSource, cfg: ProcessBagConfig, paths: dict[str, Path]) -> Path:
    if cfg.calib is not None:
        return Path(cfg.calib)
    infos = source.camera_infos
    if set(infos) != {"left", "right"}:
        raise BagFormatError(
            f"{source.path}: no camera_info for both cameras (found {sorted(infos) or 'none'}) "
            "and no --calib; pass --calib DIR or name the camera_info topics"
        )
    from pipevision.calib_files import save_ros_camera
    from pipevision.camera import CameraModel

    for side, info in infos.items():
        cam = CameraModel(
            info["width"], info["height"], info["K"], info["D"], info["distortion_model"], side
        )
        save_ros_camera(paths["calib"] / f"{side}.yaml", cam, info["R"], info["P"])
    return paths["calib"]


def bag_imu_rotation(source: BagSource, imu_frame: str, calib: Path) -> np.ndarray | None:
    """R_cam_imu for a bag's IMU (None without an IMU topic).

    The vehicle frames need T_vehicle_cam: from `calib/system_extrinsics.yaml` when there,
    else the packaged robot model's.
    """
    if source.topics.imu is None:
        return None
    if imu_frame == "cam":
        return np.eye(3)
    from pipevision.calib_files import find_system_extrinsics

    system = find_system_extrinsics(calib)
    if system is not None:
        T_vehicle_cam = system.T_vehicle_cam
    else:
        from pipevision.robot import RobotModel

        T_vehicle_cam = RobotModel.load().T_vehicle_cam
    return imu_rotation(imu_frame, T_vehicle_cam)


def process_bag(
    bag: str | Path,
    make_processor: ProcessorFactory,
    cfg: ProcessBagConfig,
    progress: Callable[[int], None] | None = None,
) -> BagReport:
    """Process one bag into its outputs; errors of the bag are reported, not raised."""
    t0 = time.perf_counter()
    paths = output_paths(bag, cfg)
    Path(cfg.out_dir).mkdir(parents=True, exist_ok=True)
    if cfg.resume and paths["summary"].is_file() and paths["rows"].is_file():
        done = json.loads(paths["summary"].read_text())
        if done.get("complete"):
            return BagReport(**{**done, "processed": 0, "seconds": 0.0})
    report: dict[str, Any] = {"bag": str(bag), "rows": str(paths["rows"]), "poses_bag": None}
    writer = ResultsWriter(paths["rows"], resume=cfg.resume)
    source: BagSource | None = None
    frame_id = "cam"
    logger = None
    try:
        topics = dict(cfg.topics)
        source = BagSource(bag, cfg.bag, skip_stamps=writer.done, topics=topics)
        calib = _calibration(source, cfg, paths)
        source.R_cam_imu = bag_imu_rotation(source, cfg.imu_frame, calib)
        process = make_processor(calib)  # fresh per bag: the pipeline's trackers keep state
        if cfg.rerun:
            from pipevision.calib_files import load_stereo
            from pipevision.io.rerun_log import RerunLogger, detection_overlays

            logger = RerunLogger(paths["rrd"], rig=load_stereo(calib), app_id=bag_name(bag))
        for frame in prefetched(source):
            frame_id = frame.frame_id
            result = process(frame)
            writer.write(result, frame.stamp_ns, frame.seq)
            if logger is not None:
                raw = getattr(process, "last", None)
                masks, lines = detection_overlays(raw, frame.left.shape[:2])
                logger.log_frame(frame, result, masks=masks, lines=lines or None)
            if progress is not None:
                progress(1)
        report["complete"] = True
    except PipevisionError as err:
        report["error"] = str(err)
    finally:
        writer.close()
        if logger is not None:
            logger.close()
    if source is not None:
        report.update(source.stats)
        report["processed"] = writer.n_written
        report["skipped"] = source.stats.get("skipped", 0)
        report.update(_write_poses(paths, source.is_ros2, frame_id))
    report["seconds"] = time.perf_counter() - t0
    out = BagReport(**report)
    paths["summary"].write_text(json.dumps(asdict(out), indent=1))
    return out


def _write_poses(paths: dict[str, Path], ros2: bool, frame_id: str) -> dict[str, Any]:
    """Rebuild the pose bag from every row of the results file (this run's and earlier)."""
    from pipevision.io.bag_writer import write_pose_bag

    rows = read_rows(paths["rows"]) if paths["rows"].is_file() else []
    target = paths["poses"]
    if target.is_dir():
        shutil.rmtree(target)
    elif target.exists():
        target.unlink()
    _, n_poses = write_pose_bag(target, rows, "mcap" if ros2 else "ros1", frame_id)
    return {
        "poses_bag": str(target),
        "detected": sum(1 for r in rows if r.get("detected")),
        "poses": n_poses,
    }


_QUEUE: Any = None  # progress queue of a worker process


def _init_worker(q: Any) -> None:
    global _QUEUE
    _QUEUE = q


def _worker(bag: str, make_processor: ProcessorFactory, cfg: ProcessBagConfig) -> BagReport:
    return process_bag(bag, make_processor, cfg, progress=lambda n: _QUEUE.put(n))


def _count_pairs(bags: Sequence[str | Path], cfg: ProcessBagConfig) -> int | None:
    try:
        return sum(len(BagSource(b, cfg.bag, topics=dict(cfg.topics))) for b in bags)
    except PipevisionError:
        return None  # a bad bag: its worker reports it; the bar has no total


def process_bags(
    bags: Sequence[str | Path],
    make_processor: ProcessorFactory,
    cfg: ProcessBagConfig,
    workers: int = 1,
    show_progress: bool = True,
) -> list[BagReport]:
    """Process several bags, `workers` at a time in worker processes (1: in this process).

    `make_processor` must be picklable (a module-level function) when workers > 1.
    """
    names = [bag_name(b) for b in bags]
    if len(set(names)) != len(names):
        raise PipevisionError(f"bags with the same name would share outputs: {names}")
    from tqdm import tqdm

    bar = tqdm(total=_count_pairs(bags, cfg), unit="pair", disable=not show_progress)
    try:
        if workers <= 1 or len(bags) == 1:

            def update(n: int) -> None:
                bar.update(n)

            return [process_bag(b, make_processor, cfg, progress=update) for b in bags]
        ctx = mp.get_context("spawn")
        q = ctx.Queue()
        with ProcessPoolExecutor(
            max_workers=min(workers, len(bags)),
            mp_context=ctx,
            initializer=_init_worker,
            initargs=(q,),
        ) as pool:
            futures = [pool.submit(_worker, str(b), make_processor, cfg) for b in bags]
            while not all(f.done() for f in futures):
                try:
                    bar.update(q.get(timeout=0.1))
                except queue.Empty:
                    pass
            while not q.empty():
                bar.update(q.get_nowait())
            return [f.result() for f in futures]
    finally:
        bar.close()


def format_reports(reports: Sequence[BagReport]) -> str:
    """A short human summary, one line per bag."""
    lines = []
    for r in reports:
        status = "ok" if r.complete else f"ERROR: {r.error}"
        lines.append(
            f"{r.bag}: {r.pairs} pairs ({r.processed} new, {r.skipped} resumed), "
            f"{r.detected} detected, {r.poses} poses, unmatched {r.unmatched_left} left / "
            f"{r.unmatched_right} right, {r.seconds:.1f} s -> {r.rows}  [{status}]"
        )
    return "\n".join(lines)
