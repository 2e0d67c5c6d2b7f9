"""`pipevision process-bag`: bags in, one result row per stereo pair and a pose bag out.

For each input bag `<name>` (a ROS 1 .bag file or a ROS 2 folder) the output folder gets

    <name>.jsonl (or .csv)   one row per pair (with calib_sha256), written and flushed as it comes
    <name>_poses.bag or _poses/   PoseStamped + DiagnosticStatus (ROS 1, or ROS 2 mcap)
    <name>.summary.json      counts (pairs, unmatched, detected, faults, ...) and the error
    <name>_calib/            left.yaml / right.yaml from the bag's camera_info (without --calib)
    <name>.overlays/         <seq>.png: what the pipeline saw (--save-overlays misses|all|every:N)
    manifest.json            how each bag's results were made (`pipevision.runs.bag_outputs`)

and with `--rerun TARGET` the pairs processed in this run go to a rerun recording: FILE.rrd
(anywhere; with several bags `{bag}` in the name, replaced by each bag's name), `web` or a
viewer's URL (`pipevision.runs.bag_checks.check_rerun_target` holds the rule).

A rerun resumes when the bag's manifest record matches (same calibration, config and bag): rows
already written are kept and their pairs are not decoded again; a bag whose summary says it
completed is skipped. A pair with a fault (`pipevision.io.bags.pair_faults`) gets a row saying
why and the bag goes on. Several bags run in parallel worker processes.
"""

from __future__ import annotations

import dataclasses
import json
import multiprocessing as mp
import multiprocessing.queues as mpq
import queue
import sys
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from pipevision.errors import (
    PipevisionError,
    ProvenanceError,
    UsageError,
)
from pipevision.io.bags.motion import bag_motion
from pipevision.io.bags.pair_faults import PairFault, fault_result
from pipevision.io.bags.prefetch import prefetched_pairs
from pipevision.io.bags.source import BagSource
from pipevision.io.results import ResultsWriter
from pipevision.output_lock import output_lock
from pipevision.provenance import check_owner
from pipevision.runs.bag_checks import check_bags, check_rerun_target, make_out_dir
from pipevision.runs.bag_config import ProcessBagConfig
from pipevision.runs.bag_outputs import (
    BagOutputs,
    bag_name,
    bag_outputs,
    overlay_file,
    prepare_outputs,
    write_poses,
)
from pipevision.runs.overlay import overlay_wanted, save_overlay
from pipevision.runs.processor_factory import (
    ProcessorFactory,
)

if TYPE_CHECKING:
    pass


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
    faults: int = 0  # rows (all runs) of pairs skipped for a fault (pipevision.io.bags.pair_faults)
    first_fault: str | None = None  # the reason of the first of them
    calib_sha256: str | None = None  # the calibration's hash (as in every row)
    complete: bool = False  # the whole bag was read
    error: str | None = None


def process_bag(
    bag: str | Path,
    make_processor: ProcessorFactory,
    cfg: ProcessBagConfig,
    progress: Callable[[int], None] | None = None,
) -> BagReport:
    """Process one bag into its outputs.

    Errors of the bag are reported (BagReport.error, the summary), not raised; earlier results
    of the bag made with another calibration, configuration or bag raise ProvenanceError.
    """
    t0 = time.perf_counter()
    out = bag_outputs(bag, cfg)
    out.out_dir.mkdir(parents=True, exist_ok=True)
    report: dict[str, Any] = {"bag": str(bag), "rows": str(out.rows), "poses_bag": None}
    try:
        probe = BagSource(bag, cfg.bag, topics=dict(cfg.topics))  # its camera_info, topics
        calib, process, record = prepare_outputs(out, probe, make_processor, cfg)
    except ProvenanceError:
        raise
    except PipevisionError as err:
        return _report(out, {**report, "error": str(err)}, t0)
    sha = record["calibration"]["sha256"]
    if cfg.resume and out.summary.is_file() and out.rows.is_file():
        done = json.loads(out.summary.read_text())
        if done.get("complete"):
            probe.close()
            return BagReport(**{**done, "processed": 0, "seconds": 0.0})
    writer = ResultsWriter(out.rows, resume=cfg.resume, fields={"calib_sha256": sha})
    frame_id = "cam"
    logger, source = None, probe
    try:
        from pipevision.calib_files import load_stereo

        rig = load_stereo(calib)
        source = BagSource(
            bag,
            cfg.bag,
            motion=bag_motion(probe.topics, cfg.imu_frame, calib),
            skip_stamps=frozenset(writer.done),
            image_size=rig.left.size,
            opened=probe,
        )
        if cfg.rerun:
            from pipevision.io.rerun.log import RerunLogger, detection_overlays

            logger = RerunLogger(out.rrd or cfg.rerun, rig=rig, app_id=out.name)
            if logger.url:  # --rerun web: where to look
                print(f"{out.name}: rerun viewer at {logger.url}", file=sys.stderr, flush=True)
        for frame in prefetched_pairs(source):  # read ahead; compressed: decoded by a pool
            if isinstance(frame, PairFault):  # skipped; the reason goes into its row
                writer.write(fault_result(frame), frame.stamp_ns, frame.seq)
                if progress is not None:
                    progress(1)
                continue
            frame_id = frame.frame_id
            detection = process.process(frame)
            result = detection.to_json()
            writer.write(result, frame.stamp_ns, frame.seq)
            if overlay_wanted(cfg.save_overlays, frame.seq, bool(result.get("detected"))):
                save_overlay(overlay_file(out, frame.seq), frame, detection, rig, "--save-overlays")
            if logger is not None:
                masks, lines = detection_overlays(detection, frame.left.shape[:2])
                logger.log_frame(frame, result, masks=masks, lines=lines or None)
            if progress is not None:
                progress(1)
        report["complete"] = True
    except PipevisionError as err:
        report["error"] = str(err)
    finally:
        writer.close()
        source.close()  # the probe's reader, taken over by `source`
        if logger is not None:
            logger.close()
    stats = {k: v for k, v in source.stats.items() if k != "faults"}
    report.update(stats, processed=writer.n_written, calib_sha256=sha)
    report.update(write_poses(out, probe.is_ros2, frame_id, record))
    return _report(out, report, t0)


def _report(out: BagOutputs, report: dict[str, Any], t0: float) -> BagReport:
    """The BagReport of a run, also written to the summary file."""
    done = BagReport(**{**report, "seconds": time.perf_counter() - t0})
    out.summary.write_text(json.dumps(asdict(done), indent=1))
    return done


_QUEUE: mpq.Queue[int] | None = None  # progress queue of a worker process


def _init_worker(q: mpq.Queue[int]) -> None:
    global _QUEUE
    _QUEUE = q


def _worker(bag: str, make_processor: ProcessorFactory, cfg: ProcessBagConfig) -> BagReport:
    queue_ = _QUEUE
    assert queue_ is not None, "_init_worker sets the queue"
    return process_bag(bag, make_processor, cfg, progress=queue_.put)


def process_bags(
    bags: Sequence[str | Path],
    make_processor: ProcessorFactory,
    cfg: ProcessBagConfig,
    workers: int = 1,
    show_progress: bool = True,
    scheduler: str | None = None,
) -> list[BagReport]:
    """Process several bags, `workers` at a time in worker processes (1: in this process).

    Every bag is checked first (`check_bags`): a bag that cannot be processed raises before
    any is started. `make_processor` must be picklable (a module-level function) when
    workers > 1 or with a `scheduler`.

    `scheduler` (tcp://HOST:PORT): process the bags on that Dask cluster, one task per bag
    (`pipevision.runs.cluster`); its workers read the bags and write into `cfg.out_dir` at the same
    paths (a shared file system). The bar then moves by a bag's pairs when the bag is done.
    """
    names = [bag_name(b) for b in bags]
    if len(set(names)) != len(names):
        raise UsageError(
            f"bags with the same name would share outputs: {names}; process them into "
            "separate --out folders"
        )
    check_rerun_target(bags, cfg.rerun)
    if scheduler is not None:
        from pipevision.runs.cluster import probe

        scheduler = probe(scheduler)  # before anything is written
    out, created = Path(cfg.out_dir), not Path(cfg.out_dir).exists()
    make_out_dir(out)
    with output_lock(out, "process-bag", discard_if_refused=created):  # docs/io.md
        return _checked_bags(bags, make_processor, cfg, workers, show_progress, scheduler)


def _checked_bags(
    bags: Sequence[str | Path],
    make_processor: ProcessorFactory,
    cfg: ProcessBagConfig,
    workers: int,
    show_progress: bool,
    scheduler: str | None,
) -> list[BagReport]:
    """`process_bags` once the folder is held: check every bag, then process them."""
    from tqdm import tqdm

    check_owner(cfg.out_dir, "process-bag", "process-bag")
    total = check_bags(bags, cfg)
    bar = tqdm(total=total, unit="pair", disable=not show_progress)
    try:
        if scheduler is not None:
            return _cluster_bags(bags, make_processor, cfg, scheduler, bar.update)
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


def _cluster_bags(
    bags: Sequence[str | Path],
    make_processor: ProcessorFactory,
    cfg: ProcessBagConfig,
    scheduler: str,
    advance: Callable[[int], object],
) -> list[BagReport]:
    """The bags' reports, in their order, from one task per bag on the Dask cluster."""
    from pipevision.runs.cluster import connect, run_tasks
    from pipevision.vision.edges.profiles import warm_up

    items = [(str(Path(b).resolve()), make_processor, _absolute(cfg)) for b in bags]
    reports: dict[int, BagReport] = {}
    with connect(scheduler, warm_up) as client:
        for i, report in run_tasks(client, process_bag, items, name="bag"):
            reports[i] = report
            advance(report.processed + report.skipped)
    return [reports[i] for i in range(len(bags))]


def _absolute(cfg: ProcessBagConfig) -> ProcessBagConfig:
    """`cfg` with absolute output and calibration paths (a worker's working folder differs)."""
    calib = None if cfg.calib is None else Path(cfg.calib).resolve()
    rrd = cfg.rerun
    if rrd is not None and rrd.endswith(".rrd"):
        rrd = str(Path(rrd).resolve())
    return dataclasses.replace(cfg, out_dir=Path(cfg.out_dir).resolve(), calib=calib, rerun=rrd)
