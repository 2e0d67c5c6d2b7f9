"""`pipevision process-bag`: ROS 1 / ROS 2 bags -> pipe poses (a rows file and a pose bag)."""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from typing import TYPE_CHECKING

from pipevision.cli import args as types
from pipevision.cli.config import add_config, pipeline_config
from pipevision.errors import EXIT_FAILED_RUN

if TYPE_CHECKING:
    from pipevision.runs.process_bag import BagReport

TOPIC_FLAGS = ("left", "right", "left_info", "right_info", "joints", "imu", "odom")


def add_topic_arguments(p: argparse.ArgumentParser) -> None:
    """The topic, pairing and processor options that bags and streams share."""
    for name, what in zip(
        TOPIC_FLAGS,
        ("left image topic (Image or CompressedImage)", "right image topic",
         "left camera_info topic", "right camera_info topic", "sensor_msgs/JointState topic",
         "sensor_msgs/Imu topic",
         "nav_msgs/Odometry topic (the camera's motion, for the line tracking)"),
        strict=True,
    ):  # fmt: skip
        flag = "--" + name.replace("_", "-")
        p.add_argument(flag, metavar="TOPIC", help=f"{what} (default: found by convention)")
    p.add_argument("--tolerance-ms", default=5.0,
                   type=types.at_most(types.positive, 1000.0, "longer than any frame period"),
                   help="largest left/right stamp difference of a pair [ms]")  # fmt: skip
    p.add_argument(
        "--imu-frame",
        default="vehicle",
        choices=("cam", "vehicle", "vehicle_flu"),
        help="axes of the IMU: cam, vehicle (x fwd, y stbd, z down) or vehicle_flu (ROS FLU)",
    )
    p.add_argument(
        "--no-tracking",
        action="store_true",
        help="detect in every frame (default: track the edge lines between frames)",
    )
    add_config(p)
    p.add_argument(
        "--processor",
        type=types.factory_spec,
        metavar="MODULE:FUNCTION",
        help="factory(calib_dir) -> processor "
        "(default: pipevision.vision.pipeline.Pipeline.from_calib)",
    )


def topic_overrides(args: argparse.Namespace) -> tuple[tuple[str, str], ...]:
    """(role, topic) for every topic option given."""
    return tuple((n, getattr(args, n)) for n in TOPIC_FLAGS if getattr(args, n) is not None)


def add(sub: argparse._SubParsersAction) -> None:
    """Declare `process-bag`."""
    p = sub.add_parser("process-bag", help="ROS 1 / ROS 2 bags -> pipe poses (rows + pose bag)")
    p.add_argument("bags", nargs="+", metavar="BAG", help=".bag files or ROS 2 bag folders")
    p.add_argument("--calib", default=None, help="calibration folder (default: camera_info)")
    p.add_argument("--out", type=types.out_dir, required=True, help="output folder (created)")
    p.add_argument("--format", default="jsonl", choices=("jsonl", "csv"), help="row file format")
    p.add_argument("--workers", type=types.count, default=None,
                   help="bags processed in parallel in local processes (1)")  # fmt: skip
    p.add_argument("--scheduler", type=types.scheduler_address, default=None,
                   metavar="tcp://HOST:PORT",
                   help="process the bags on this Dask scheduler's workers, one task per "
                   "bag; they must see the bags and --out at the same paths "
                   "(docs/scale-out.md)")  # fmt: skip
    p.add_argument("--no-resume", action="store_true", help="start afresh, ignore earlier rows")
    p.add_argument("--rerun", type=types.rerun_target, default=None, metavar="TARGET",
                   nargs="?", const=True,  # the old switch: told the new form in `run`
                   help="also log to FILE.rrd (several bags: {bag} in the name, e.g. "
                   "'out/{bag}.rrd', one file per bag), 'web' (one bag) or a rerun+http:// "
                   "viewer URL")  # fmt: skip
    p.add_argument("--save-overlays", type=types.overlay_rows, default=None,
                   metavar="ROWS",
                   help="draw what the pipeline saw (as `detect --save-overlay`) into "
                   "OUT/<bag>.overlays/<seq>.png for ROWS: misses (the pairs without a "
                   "detection), all, or every:N (seq %% N == 0)")  # fmt: skip
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_topic_arguments(p)
    p.set_defaults(run=run, parser=p)


def run(args: argparse.Namespace) -> int:
    """Process the bags; exit 1 when one was not read to its end."""
    from pathlib import Path

    from pipevision.io.bags.source import BagConfig
    from pipevision.runs.process_bag import (
        ProcessBagConfig,
        process_bags,
    )
    from pipevision.runs.processor_factory import load_factory

    if args.scheduler is not None and args.workers is not None:
        from pipevision.errors import UsageError

        raise UsageError(
            "--workers N runs local processes, --scheduler the cluster's workers: give one"
        )
    if args.rerun is True:
        from pipevision.errors import UsageError

        raise UsageError(
            "--rerun takes a TARGET: FILE.rrd (several bags: {bag} in the name), 'web' or a "
            f"rerun+http:// URL; for the old OUT/<bag>.rrd pass --rerun '{args.out}/{{bag}}.rrd'"
        )
    cfg = ProcessBagConfig(
        out_dir=Path(args.out),
        calib=Path(args.calib) if args.calib else None,
        results_format=args.format,
        resume=not args.no_resume,
        bag=BagConfig(tolerance_s=args.tolerance_ms * 1e-3),
        imu_frame=args.imu_frame,
        topics=topic_overrides(args),
        rerun=args.rerun,
        save_overlays=args.save_overlays,
    )
    config = pipeline_config(args) if args.config else None
    factory = load_factory(args.processor, tracking=not args.no_tracking, config=config)
    reports = process_bags(
        args.bags, factory, cfg, workers=args.workers or 1, show_progress=not args.no_progress,
        scheduler=args.scheduler,
    )  # fmt: skip
    print(format_reports(reports))
    return 0 if all(r.complete and not nothing_useful(r) for r in reports) else EXIT_FAILED_RUN


def nothing_useful(r: BagReport) -> str | None:
    """Why a bag that was read to its end gave nothing to use (None when it gave something)."""
    if r.pairs == 0:
        return "no stereo pair in the bag"
    if r.faults >= r.pairs:
        return (
            f"all {r.pairs} pairs skipped for a fault, the first: {r.first_fault} (is --calib "
            "the calibration of these cameras?)"
        )
    return None


def format_reports(reports: Sequence[BagReport]) -> str:
    """A short human summary: one line per bag, and one more for a bag with skipped pairs."""
    lines = []
    for r in reports:
        useless = nothing_useful(r) if r.complete else None
        status = (
            f"ERROR: {r.error}" if not r.complete else f"FAILED: {useless}" if useless else "ok"
        )
        lines.append(
            f"{r.bag}: {r.pairs} pairs ({r.processed} new, {r.skipped} resumed), "
            f"{r.detected} detected, {r.poses} poses, {r.faults} faults, unmatched "
            f"{r.unmatched_left} left / {r.unmatched_right} right, {r.seconds:.1f} s "
            f"-> {r.rows}  [{status}]"
        )
        if r.faults:
            lines.append(
                f"  {r.faults} pairs skipped for a fault (reasons in the rows' "
                f"diagnostics.reason), the first: {r.first_fault}"
            )
    return "\n".join(lines)
