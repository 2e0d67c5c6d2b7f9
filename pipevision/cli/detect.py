"""`pipevision detect`: the pipe in one stereo pair, poses in the left camera frame."""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from pipevision.cli import args as types
from pipevision.cli.config import add_config, pipeline_config
from pipevision.cli.vectors import add_vector
from pipevision.pipe_spec import PIPE_LENGTH_M, PIPE_RADIUS_M


def add(sub: argparse._SubParsersAction) -> None:
    """Declare `detect`."""
    p = sub.add_parser("detect", help="find the pipe in one stereo pair (poses in the left camera)")
    p.add_argument("--calib", required=True, help="calibration folder (left.yaml/right.yaml)")
    p.add_argument("left", help="left image file")
    p.add_argument("right", help="right image file")
    add_vector(
        p,
        "--gravity",
        3,
        "gravity direction in the left camera frame, gx,gy,gz (gives T_cam_pipe); "
        "negative values work as written: --gravity -0.03,0.6,0.8",
        nonzero=True,
    )
    add_vector(p, "--joints", 7, "arm joint angles q1,...,q7 [rad] (masks the arm)",
               max_abs=2 * math.pi, unit="radians (degrees are larger than 2 pi)")  # fmt: skip
    add_config(p)
    p.add_argument("--radius", type=types.positive, default=None,
                   help=f"pipe radius [m] (default: the config's, {PIPE_RADIUS_M})")  # fmt: skip
    p.add_argument("--length", type=types.positive, default=None,
                   help=f"pipe length [m] (default: the config's, {PIPE_LENGTH_M})")  # fmt: skip
    p.add_argument(
        "--bit-depth",
        type=types.bit_depth,
        default=None,
        metavar="N",
        help="bits used by 16-bit images, e.g. 12 (default: guessed, with a warning)",
    )
    p.add_argument("--json", action="store_true", help="print the JSON object")
    p.add_argument(
        "--rerun",
        type=types.rerun_target,
        default=None,
        metavar="TARGET",
        help="also log to FILE.rrd or 'web'",
    )
    p.add_argument(
        "--save-overlay",
        type=types.image_file,
        default=None,
        metavar="FILE.png",
        help="draw the ROI, the arm mask, the edges, the lines and the axis on both images",
    )
    p.set_defaults(run=run, parser=p)


def run(args: argparse.Namespace) -> int:
    """Detect, print the result, then log it (a logging failure leaves the result printed)."""
    from pipevision.runs.detect_files import check_rerun_file, detect_files, log_detection
    from pipevision.runs.overlay import check_overlay_file, save_overlay, settings_hint
    from pipevision.vision.detection_text import format_detection

    cfg = pipeline_config(args)
    if args.rerun and args.rerun.endswith(".rrd"):
        check_rerun_file(Path(args.rerun))
    if args.save_overlay:
        check_overlay_file(Path(args.save_overlay), [args.left, args.right])
    result = detect_files(
        args.calib,
        args.left,
        args.right,
        cfg,
        gravity_cam=args.gravity,
        q_arm=args.joints,
        bit_depth=args.bit_depth,
    )
    doc = result.detection.to_json()
    print(json.dumps(doc) if args.json else format_detection(doc), flush=True)
    if not args.json and (hint := settings_hint(result.detection)):
        print(f"settings that decide it: {hint}", flush=True)
    if args.save_overlay:
        where = save_overlay(args.save_overlay, result.frame, result.detection, result.pipeline.rig)
        print(f"overlay: {where}", file=sys.stderr)
    if args.rerun:
        print(f"rerun: {log_detection(args.rerun, result)}", file=sys.stderr)
    return 0
