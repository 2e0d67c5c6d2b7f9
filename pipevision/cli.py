"""The `pipevision` command: argument parsing only; the work is done by library functions.

Each subcommand has an `_add_<name>` function that declares its arguments and a
`_run_<name>` function that calls the library and prints the result.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from pipevision.errors import PipevisionError


def _add_render(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("render", help="render one synthetic underwater stereo pair with its truth")
    p.add_argument(
        "--condition", default="clear", help="clear, night, slightly_turbid or very_turbid"
    )
    p.add_argument("--seed", type=int, default=0, help="seed of the scene and the sensor noise")
    p.add_argument("--calib", default=None, help="calibration folder (default: calib/sim)")
    p.add_argument("--binning", type=int, default=1, choices=(1, 2), help="2 for 2x2 binning")
    p.add_argument("--out", required=True, help="output folder (created)")
    p.set_defaults(run=_run_render)


def _run_render(args: argparse.Namespace) -> int:
    from pipevision.sim.render_cli import render_to_folder

    out = render_to_folder(
        args.out, condition=args.condition, seed=args.seed, calib=args.calib, binning=args.binning
    )
    print(out)
    return 0


def _add_demo(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("demo", help="run the default synthetic scenario")
    p.add_argument("--out", default="out/demo", help="output folder (created)")
    p.set_defaults(run=_run_demo)


def _run_demo(args: argparse.Namespace) -> int:
    from pipevision.sim.render_cli import render_demo

    print(render_demo(args.out))
    return 0


def _add_calibrate(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("calibrate", help="calibrate the stereo rig or the camera-to-arm extrinsics")
    p.set_defaults(run=lambda args: (p.print_help(), 2)[1])
    csub = p.add_subparsers(dest="calibrate_command", metavar="WHAT")

    def common(q: argparse.ArgumentParser) -> None:
        q.add_argument("--pattern", required=True, help="inner corners COLSxROWS, e.g. 9x6")
        q.add_argument("--square", type=float, required=True, help="square side [m]")
        q.add_argument("--out", required=True, help="output folder (created or updated)")
        q.add_argument("--drop-outliers", action="store_true", help="recalibrate without them")
        q.add_argument("--min-views", type=int, default=6, help="fewest usable views (6)")
        q.add_argument(
            "--subpix-window",
            type=int,
            default=None,
            metavar="PX",
            help="cornerSubPix half-window (default: 0.4 x corner spacing, <= 11)",
        )
        q.add_argument(
            "--plain-opencv-corners",
            action="store_true",
            help="no grid check/repair of the corners (to compare with OpenCV)",
        )
        q.add_argument("--workers", type=int, default=2, help="corner detection processes")
        q.add_argument("--no-progress", action="store_true", help="no progress bars")

    s = csub.add_parser("stereo", help="intrinsics and relative pose from checkerboard pairs")
    s.add_argument("--left", required=True, help="glob of the left images (quote it)")
    s.add_argument("--right", required=True, help="glob of the right images (quote it)")
    common(s)
    s.add_argument("--model", default="plumb_bob", choices=("plumb_bob", "rational_polynomial"))
    s.add_argument("--k3", action="store_true", help="plumb_bob: estimate k3 too (no camchain)")
    s.add_argument(
        "--fix-intrinsics", action="store_true", help="stereo step keeps the per-camera intrinsics"
    )
    s.set_defaults(run=_run_calibrate_stereo)

    y = csub.add_parser("system", help="camera pose in the arm base from a board on the wrist")
    y.add_argument("--images", required=True, help="glob of the (left) camera images (quote it)")
    common(y)
    y.add_argument("--joints", help="joints.csv (image,q1..q7 [rad]) or .yaml per image")
    y.add_argument("--poses", help="file of 4x4 poses, one per image in sorted order")
    y.add_argument(
        "--poses-convention",
        default="T_base_gripper",
        choices=("T_base_gripper", "T_gripper_base"),
        help="gripper pose in the base, or its inverse (robot_cali.txt)",
    )
    y.add_argument("--poses-unit", default="m", choices=("m", "cm", "mm"))
    y.add_argument(
        "--arrangement",
        default="eye-to-hand",
        choices=("eye-to-hand", "eye-in-hand"),
        help="eye-to-hand: camera fixed, board on the wrist (MARIS)",
    )
    y.add_argument(
        "--method",
        default=None,
        help="chain (needs --board-transform), tsai, park, horaud, andreff, "
        "daniilidis, shah, li (default: chain with --board-transform, else park)",
    )
    y.add_argument("--board-transform", help="text file, 4x4 board pose in the link [m]")
    y.add_argument(
        "--calib",
        help="intrinsics: calibration folder or camchain.yaml "
        "(default: calibrate them from these images)",
    )
    y.add_argument("--link", default="arm_link_7", help="link holding the board (arm_link_7)")
    y.add_argument("--urdf", default=None, help="robot model (default: the packaged URDF)")
    y.add_argument("--no-refine", action="store_true", help="skip the reprojection refinement")
    y.set_defaults(run=_run_calibrate_system)


def _run_calibrate_stereo(args: argparse.Namespace) -> int:
    from pipevision.calibration.corners import Board
    from pipevision.calibration.intrinsics import CalibConfig
    from pipevision.calibration.workflow import run_stereo

    config = CalibConfig(
        distortion_model=args.model,
        fix_k3=not args.k3,
        fix_intrinsics=args.fix_intrinsics,
        min_views=args.min_views,
        drop_outliers=args.drop_outliers,
        workers=args.workers,
        subpix_window_px=args.subpix_window,
        check_grid=not args.plain_opencv_corners,
    )
    board = Board.parse(args.pattern, args.square)
    _, summary = run_stereo(
        args.left,
        args.right,
        board,
        args.out,
        config,
        progress=not args.no_progress,
    )
    print(summary)
    return 0


def _run_calibrate_system(args: argparse.Namespace) -> int:
    from pipevision.calibration.corners import Board
    from pipevision.calibration.intrinsics import CalibConfig
    from pipevision.calibration.system_calib import SystemConfig
    from pipevision.calibration.workflow import ArmInput, run_system

    method = args.method or ("chain" if args.board_transform else "park")
    config = SystemConfig(
        arrangement=args.arrangement,
        method=method,
        refine=not args.no_refine,
        min_views=args.min_views,
        drop_outliers=args.drop_outliers,
        calib=CalibConfig(
            min_views=args.min_views,
            workers=args.workers,
            subpix_window_px=args.subpix_window,
            check_grid=not args.plain_opencv_corners,
        ),
    )
    arm = ArmInput(
        joints=args.joints,
        poses=args.poses,
        poses_convention=args.poses_convention,
        poses_unit=args.poses_unit,
        link=args.link,
        urdf=args.urdf,
    )
    board = Board.parse(args.pattern, args.square)
    _, summary = run_system(
        args.images,
        arm,
        board,
        args.out,
        config,
        args.calib,
        args.board_transform,
        progress=not args.no_progress,
    )
    print(summary)
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the `pipevision` command, with every subcommand."""
    parser = argparse.ArgumentParser(
        prog="pipevision",
        description="Stereo vision and task-priority control for underwater pipe grasping.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for add in (_add_render, _add_demo, _add_calibrate):
        add(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the `pipevision` command; returns the process exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if not hasattr(args, "run"):
        parser.print_help()
        return 2
    try:
        return int(args.run(args))
    except PipevisionError as err:
        print(f"pipevision {args.command}: error: {err}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"pipevision {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
