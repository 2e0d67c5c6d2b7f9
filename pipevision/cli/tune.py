"""`pipevision tune`: settings learned from a few of the user's frames, for `--config`."""

from __future__ import annotations

import argparse

from pipevision.cli import args as types
from pipevision.cli.config import add_config, pipeline_config


def _box(text: str) -> tuple[int, int, int, int]:
    """x0,y0,x1,y1 in pixels of the left image."""
    try:
        x0, y0, x1, y1 = (int(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected x0,y0,x1,y1 in pixels, got {text!r}") from None
    if x1 <= x0 or y1 <= y0 or min(x0, y0) < 0:
        raise argparse.ArgumentTypeError(f"expected 0 <= x0 < x1 and 0 <= y0 < y1, got {text!r}")
    return x0, y0, x1, y1


def add(sub: argparse._SubParsersAction) -> None:
    """Declare `tune`."""
    p = sub.add_parser(
        "tune", help="learn the pipe's colour model and edge thresholds from a few stereo frames"
    )
    p.add_argument("--calib", required=True, help="calibration folder (left.yaml/right.yaml)")
    p.add_argument("source", help="folder of image pairs (left/, right/ or left*, right*) or bag")
    p.add_argument("--out", required=True, metavar="FILE.yaml", help="settings file to write")
    p.add_argument(
        "--box", type=_box, metavar="X0,Y0,X1,Y1", help="the pipe's box in the left images [px]"
    )
    p.add_argument("--frames", type=types.count, default=10, help="frames read from the source")
    add_config(p)
    p.set_defaults(run=run, parser=p)


def run(args: argparse.Namespace) -> int:
    """Learn, write, print the rates before and after."""
    from pipevision.runs.tune_files import tune_files

    cfg = pipeline_config(args)
    job = tune_files(args.calib, args.source, args.out, cfg, args.box, args.frames)
    r = job.result
    for note in r.notes:
        print(f"tune: {note}")
    print(
        f"tune: learned from {r.n_learned} of {job.n_frames} frames; detection rate on them "
        f"{r.rate_before:.0%} before, {r.rate_after:.0%} after; wrote {job.out} (--config)"
    )
    return 0
