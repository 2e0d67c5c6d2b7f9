"""`pipevision stream`: run the pipeline on a source and publish the poses (ZeroMQ PUB)."""

from __future__ import annotations

import argparse

from pipevision.cli import args as types
from pipevision.cli.bags import add_topic_arguments, topic_overrides
from pipevision.cli.config import pipeline_config
from pipevision.errors import EXIT_FAILED_RUN


def add(sub: argparse._SubParsersAction) -> None:
    """Declare `stream`."""
    p = sub.add_parser("stream", help="run the pipeline on a source and publish poses (ZeroMQ)")
    p.add_argument(
        "source",
        help="'render', sim:ENDPOINT (the frames of a `pipevision sim "
        "plant --bind ENDPOINT`), a bag (.bag or ROS 2 folder) or an image folder",
    )
    p.add_argument("--calib", default=None,
                   help="calibration folder (a bag: its own camera_info when left out; an "
                   "image folder: required; render: the rendered rig; sim: the plant's, "
                   "calib/sim, at --scale)")  # fmt: skip
    p.add_argument("--endpoint", type=types.endpoint, default="tcp://127.0.0.1:5556",
                   help="ZeroMQ endpoint to bind: tcp://HOST:PORT (1-65535, * for a free one) "
                   "or ipc://PATH")  # fmt: skip
    p.add_argument("--realtime", action="store_true", help="pace frames by their stamps")
    p.add_argument("--max-frames", type=types.count, default=None,
                   help="stop after this many frames (>= 1; default: all)")  # fmt: skip
    p.add_argument("--max-age", type=types.positive, default=0.5,
                   help="poses older than this are flagged stale [s]")  # fmt: skip
    p.add_argument("--start-delay", default=0.5,
                   type=types.at_most(types.non_negative, 3600.0, "an hour; longer is a mistake"),
                   help="time for subscribers to join before the first pose [s]")  # fmt: skip
    p.add_argument("--n", type=types.count, default=100, help="render: number of frames")
    p.add_argument("--seed", type=types.seed, default=0, help="render: scene seed")
    types.add_water(p, "render: water condition")
    p.add_argument(
        "--scale",
        type=types.image_scale,
        default=0.5,
        help="render, sim: image scale of calib/sim (sim: the plant's --scale)",
    )
    p.add_argument(
        "--idle-timeout",
        type=types.positive,
        default=10.0,
        help="sim: stop when the plant sends no frame for this long [s] (the first "
        "frame is awaited 60 s)",
    )
    p.add_argument(
        "--rerun",
        type=types.rerun_target,
        default=None,
        metavar="TARGET",
        help="FILE.rrd, 'web' or a URL",
    )
    add_topic_arguments(p)
    p.set_defaults(run=run, parser=p)


def run(args: argparse.Namespace) -> int:
    """Stream until the source ends (or --max-frames); print the statistics."""
    from pipevision.io.bags.source import BagConfig
    from pipevision.runs.stream_run import StreamJob, format_stream_stats, stream_source

    job = StreamJob(
        source=args.source,
        calib=args.calib,
        endpoint=args.endpoint,
        processor=args.processor,
        imu_frame=args.imu_frame,
        tracking=not args.no_tracking,
        config=pipeline_config(args) if args.config else None,
        realtime=args.realtime,
        max_frames=args.max_frames,
        max_age_s=args.max_age,
        start_delay_s=args.start_delay,
        rerun=args.rerun,
        render={"n": args.n, "seed": args.seed, "condition": args.water, "scale": args.scale},
        sim={"scale": args.scale, "idle_timeout_s": args.idle_timeout},
        bag={
            "config": BagConfig(tolerance_s=args.tolerance_ms * 1e-3),
            "topics": dict(topic_overrides(args)),
        },
    )
    stats = stream_source(job, say=lambda line: print(line, flush=True))
    print(format_stream_stats(stats))
    return 0 if stats.frames else EXIT_FAILED_RUN  # nothing streamed: the job did not happen
