"""`pipevision stream`: run the pipeline on a source and publish every pose as it is found."""

from __future__ import annotations

import functools
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from pipevision.errors import BagFormatError, ConfigError, PipevisionError, UsageError
from pipevision.io.stream.frames import SIM_PREFIX, open_sim_source
from pipevision.io.stream.poses import PosePublisher
from pipevision.runs.sim_frames import check_sim_frame, mission_processor, sim_rig
from pipevision.vision.detection import Detection
from pipevision.vision.frame import StereoFrame
from pipevision.vision.frame_source import FrameSource
from pipevision.vision.processor import Processor

if TYPE_CHECKING:
    from pipevision.io.rerun.log import RerunLogger
    from pipevision.runs.processor_factory import ProcessorFactory
    from pipevision.vision.pipeline import PipelineConfig


def is_bag(path: str | Path) -> bool:
    """True for a ROS 1 .bag file or a ROS 2 bag folder (metadata.yaml inside)."""
    p = Path(path)
    return (p.is_file() and p.suffix == ".bag") or (p.is_dir() and (p / "metadata.yaml").is_file())


def open_source(spec: str | Path, **kwargs: Any) -> FrameSource:
    """A FrameSource for "render", "sim:ENDPOINT", a bag, or an image folder.

    Keyword arguments go to RenderSource (n, seed, condition, scale, ...), SimSource
    (idle_timeout_s, n, rig; `open_sim_source`), BagSource (config, motion, topic names) or
    ImageFolderSource (period_ns, gravity_cam, q_arm). A bag's
    pairs with a fault are skipped (counted in `StreamStats.faults`; the bag's `faults` list
    says why).

    Raises:
        BagFormatError: the bag cannot be read or holds no stereo pair (it is opened here).
        PipevisionError: `spec` is none of these.
    """
    from pipevision.io.sources import ImageFolderSource
    from pipevision.sim.render.render_source import RenderSource

    if str(spec) == "render":
        return RenderSource(**kwargs)
    if str(spec).startswith(SIM_PREFIX):
        return open_sim_source(str(spec), **kwargs)  # a SimSource
    if is_bag(spec):
        from pipevision.io.bags.source import BagSource

        return BagSource(spec, **kwargs)
    path = Path(spec)
    if path.suffix == ".bag" and not path.exists():
        raise BagFormatError(f"{path}: bag not found; check the path")
    if path.is_dir() and (any(path.glob("*.db3")) or any(path.glob("*.mcap"))):
        raise BagFormatError(
            f"{path}: a ROS 2 bag folder without metadata.yaml; recreate it with "
            f"`ros2 bag reindex {path}`, then pass the folder again"
        )
    if path.is_dir():
        return ImageFolderSource(spec, **kwargs)
    raise PipevisionError(
        f"source {spec!r}: expected 'render', sim:ENDPOINT (a `pipevision sim plant`), a .bag "
        "file, a ROS 2 bag folder or an image folder"
    )


@dataclass(frozen=True)
class StreamStats:
    """What a stream run did; latencies from frame arrival to publishing [s]."""

    frames: int
    valid: int  # poses with T_cam_pipe
    stale: int  # poses flagged stale
    latency_median_s: float
    latency_p95_s: float
    rate_hz: float  # frames per second over the run
    faults: int = 0  # pairs of a bag skipped for a fault (`pipevision.io.bags.pair_faults`)


def run_stream(
    source: FrameSource,
    process: Processor,
    publisher: PosePublisher,
    *,
    realtime: bool = False,
    max_frames: int | None = None,
    on_result: Callable[[StereoFrame, Detection], None] | None = None,
    check_first: Callable[[StereoFrame], None] | None = None,
) -> StreamStats:
    """Process frames from `source` and publish each result.

    Args:
        source: the frames.
        process: the pipeline (a `Detection` per frame, published as its JSON).
        publisher: where to publish.
        realtime: pace the frames by their stamps (a recorded bag played back as if live).
        max_frames: stop after this many frames (>= 1; None: the whole source).
        on_result: called with each frame and its detection (e.g. rerun logging).
        check_first: called with the first frame before it is processed (raises when the
            source does not fit the calibration).
    """
    if max_frames is not None and not (isinstance(max_frames, int) and max_frames >= 1):
        raise UsageError(f"--max-frames: expected an integer >= 1 (or none), got {max_frames!r}")
    latencies: list[float] = []
    n_valid = n_stale = 0
    t_start = time.monotonic()
    first_stamp: int | None = None
    for frame in source:
        if check_first is not None and not latencies:
            check_first(frame)
        if realtime:
            first_stamp = frame.stamp_ns if first_stamp is None else first_stamp
            wait = (frame.stamp_ns - first_stamp) * 1e-9 - (time.monotonic() - t_start)
            if wait > 0:
                time.sleep(wait)
        received = time.monotonic_ns()
        detection = process.process(frame)
        msg = publisher.publish(
            detection.to_json(), frame.stamp_ns, frame.seq, frame.frame_id, received
        )
        latencies.append((time.monotonic_ns() - received) * 1e-9)
        n_valid += msg["valid"]
        n_stale += msg["stale"]
        if on_result is not None:
            on_result(frame, detection)
        if max_frames is not None and len(latencies) >= max_frames:
            break
    elapsed = time.monotonic() - t_start
    lat = np.asarray(latencies) if latencies else np.array([np.nan])
    return StreamStats(
        frames=len(latencies),
        valid=n_valid,
        stale=n_stale,
        latency_median_s=float(np.median(lat)),
        latency_p95_s=float(np.percentile(lat, 95)),
        rate_hz=len(latencies) / elapsed if elapsed > 0 else float("nan"),
        faults=len(source.faults),
    )


@dataclass(frozen=True)
class StreamJob:
    """What `pipevision stream` runs: a source, a processor, where to publish.

    `source` is "render", "sim:ENDPOINT", a bag, or an image folder (`open_source`); `calib` is
    required for bags and folders (a rendered source brings its own rig; a `sim:` source's rig
    is `calib/sim` at `sim["scale"]`, see `sim_rig`, unless `calib` is given); `processor` names
    a factory
    "module:function" (None: the pipeline, tracking the lines unless `tracking` is False);
    `render` and `bag` hold the keyword arguments of
    RenderSource and BagSource (e.g. n, seed, condition, scale; config, topic names).
    """

    source: str
    calib: str | Path | None = None
    endpoint: str = "tcp://127.0.0.1:5556"
    processor: str | None = None
    imu_frame: str = "vehicle"  # axes of a bag's IMU (see process_bag.set_bag_motion)
    realtime: bool = False  # pace the frames by their stamps
    max_frames: int | None = None  # stop after this many (>= 1), None: all
    max_age_s: float = 0.5  # poses older than this are flagged stale [s]
    start_delay_s: float = 0.5  # time for subscribers to join before the first pose [s]
    rerun: str | None = None  # FILE.rrd, "web" or a viewer URL
    tracking: bool = True  # track the edge lines between frames (False: --no-tracking)
    config: PipelineConfig | None = None  # the pipeline's settings (--config), None: defaults
    render: dict[str, Any] = field(default_factory=dict)
    bag: dict[str, Any] = field(default_factory=dict)
    sim: dict[str, Any] = field(default_factory=dict)  # scale, idle_timeout_s, n (sim:ENDPOINT)

    def __post_init__(self) -> None:
        """Check the numbers (the command line checks them too, with the flag's name)."""
        if self.max_frames is not None and self.max_frames < 1:
            raise ConfigError(f"StreamJob.max_frames must be >= 1, got {self.max_frames}")
        for name in ("max_age_s", "start_delay_s"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v >= (0 if name == "start_delay_s" else 1e-12)):
                raise ConfigError(f"StreamJob.{name} must be a finite number >= 0, got {v}")


def stream_source(job: StreamJob, say: Callable[[str], None] = print) -> StreamStats:
    """Open the job's source, run the processor on it and publish every pose.

    A rendered source without `calib` gets its rig written to a temporary calibration folder;
    a bag's IMU rotation comes from `job.imu_frame` and the calibration. `say` receives the
    status lines (the endpoint bound, the rerun viewer's URL).

    Raises:
        ConfigError: no calibration for a bag or folder source.
        OutputError: the endpoint cannot be bound.
    """
    from pipevision.io.bags.source import BagSource
    from pipevision.runs.bag_outputs import write_camera_infos
    from pipevision.runs.processor_factory import build_processor, load_factory

    sim = job.source.startswith(SIM_PREFIX)
    factory: ProcessorFactory
    if sim and job.processor is None and job.config is None:
        factory = functools.partial(mission_processor, tracking=job.tracking)
    else:
        factory = load_factory(job.processor, tracking=job.tracking, config=job.config)
    kwargs: dict[str, Any] = {}
    if job.source == "render":
        kwargs = {"arm": "reach", **job.render}
    elif sim:
        kwargs = {k: v for k, v in job.sim.items() if k != "scale"}
    elif is_bag(job.source):
        kwargs = dict(job.bag)
    bag = is_bag(job.source)
    if not (job.source == "render" or sim or Path(job.source).exists()):
        guess = " (did you mean render?)" if job.source.lower() == "render" else ""
        raise PipevisionError(
            f"stream {job.source}: no such file or folder{guess}; a source is render, "
            "sim:ENDPOINT, a bag or a folder of image pairs"
        )
    if job.calib is None and not (job.source == "render" or sim or bag):
        raise ConfigError(f"stream {job.source}: an image folder needs --calib DIR")
    scale = float(job.sim.get("scale", 0.5))
    if sim:
        kwargs["rig"] = sim_rig(scale, job.calib)  # ConfigError before binding
    with (
        PosePublisher(job.endpoint, max_age_s=job.max_age_s) as pub,  # bind first: fail fast
        open_source(job.source, **kwargs) as opened,
        tempfile.TemporaryDirectory() as tmp,
    ):
        calib = Path(job.calib) if job.calib is not None and not sim else Path(tmp)
        if job.calib is None and bag and isinstance(opened, BagSource):
            write_camera_infos(opened, calib)  # a bag's own camera_info, as process-bag's
        elif job.calib is None or sim:
            from pipevision.calib_files import save_stereo

            if opened.rig is None:
                raise ConfigError(f"stream {job.source}: the source has no rig; pass --calib DIR")
            save_stereo(opened.rig, calib)
        with _moving(opened, job.imu_frame, calib) as source:
            process = build_processor(factory, calib)
            on_result, logger = _rerun_hook(job.rerun, calib, source, say)
            if job.rerun is not None and job.rerun.endswith(".rrd"):
                recording_manifest(job, calib, process.cfg)
            say(f"publishing poses on {pub.endpoint}")
            time.sleep(job.start_delay_s)
            rig = opened.rig
            check = None
            if sim and rig is not None:
                check = functools.partial(check_sim_frame, rig=rig, scale=scale)
            try:
                return run_stream(
                    source,
                    process,
                    pub,
                    realtime=job.realtime,
                    max_frames=job.max_frames,
                    on_result=on_result,
                    check_first=check,
                )
            finally:
                if logger is not None:
                    logger.close()


def _moving(source: FrameSource, imu_frame: str, calib: Path) -> FrameSource:
    """A bag's source again with its IMU and odometry read (`bag_motion`); other sources as is."""
    from pipevision.io.bags.motion import bag_motion
    from pipevision.io.bags.source import BagSource

    if not isinstance(source, BagSource):
        return source
    motion = bag_motion(source.topics, imu_frame, calib)  # gravity; odometry when there
    return BagSource(
        source.path,
        source.config,
        motion=motion,
        skip_stamps=source.skip_stamps,
        image_size=source.image_size,
        opened=source,
    )


def recording_manifest(
    job: StreamJob, calib: Path, pipeline_config: PipelineConfig | None = None
) -> Path:
    """FILE.manifest.json beside a stream's FILE.rrd: how the recording was made.

    The job, the pipeline's config, the calibration's hash and the source (a bag or folder, with
    sizes and mtimes), as `pipevision.provenance.make_record` writes for every output.
    """
    from pipevision.provenance import calibration_record, make_record, write_json_atomic

    rrd = Path(str(job.rerun))
    inputs = [job.source] if job.source != "render" and Path(job.source).exists() else []
    config = {"job": job, "pipeline": pipeline_config}
    record = make_record("stream-recording", config, calibration_record(calib), inputs)
    return write_json_atomic(rrd.with_name(rrd.stem + ".manifest.json"), record)


def _rerun_hook(
    target: str | None, calib: Path, source: FrameSource, say: Callable[[str], None]
) -> tuple[Callable[[StereoFrame, Detection], None] | None, RerunLogger | None]:
    """The per-frame rerun logging callback and its logger (None, None without a target)."""
    if not target:
        return None, None
    from pipevision.calib_files import load_stereo
    from pipevision.io.rerun.log import RerunLogger, detection_overlays

    logger = RerunLogger(target, rig=load_stereo(calib))
    if logger.url:
        say(f"rerun: {logger.url}")
    truths = source.truths

    def on_result(frame: StereoFrame, detection: Detection) -> None:
        truth = truths.get(frame.stamp_ns) if truths is not None else None
        masks, lines = detection_overlays(detection, frame.left.shape[:2])
        logger.log_frame(frame, detection.to_json(), truth=truth, masks=masks, lines=lines or None)

    return on_result, logger


def format_stream_stats(stats: StreamStats) -> str:
    """One line: frames, poses, stale, rate and latency (or why there was nothing to stream)."""
    if stats.frames == 0:
        return (
            "0 frames: the source gave none (sim:ENDPOINT: is `pipevision sim plant` running "
            "and bound there? a bag: does it hold stereo pairs?)"
        )
    return (
        f"{stats.frames} frames, {stats.valid} poses, {stats.stale} stale, "
        f"{stats.rate_hz:.1f} Hz, latency median {stats.latency_median_s * 1e3:.1f} ms "
        f"(p95 {stats.latency_p95_s * 1e3:.1f} ms)"
    )
