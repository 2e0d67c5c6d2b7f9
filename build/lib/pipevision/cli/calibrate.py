"""`pipevision calibrate stereo|system`: the stereo rig, or the camera in the arm base."""

from __future__ import annotations

import argparse
from typing import Any

from pipevision.cli import args as types
from pipevision.errors import EXIT_USAGE, UsageError


def _common(q: argparse.ArgumentParser) -> None:
    q.add_argument(
        "--pattern",
        type=types.board_pattern,
        required=True,
        help="inner corners COLSxROWS, e.g. 9x6",
    )
    q.add_argument("--square", type=types.positive, required=True, help="square side [m]")
    q.add_argument("--out", type=types.out_dir, required=True, help="output folder")
    q.add_argument("--drop-outliers", action="store_true", help="recalibrate without them")
    q.add_argument("--min-views", type=types.count, default=6, help="fewest usable views")
    q.add_argument("--subpix-window", type=types.count, default=None, metavar="PIXELS",
                   help="cornerSubPix half-window (default: 0.4 x spacing, <= 11)")  # fmt: skip
    q.add_argument("--plain-opencv-corners", action="store_true",
                   help="no grid check/repair of the corners (to compare with OpenCV)")  # fmt: skip
    q.add_argument("--workers", type=types.count, default=2, help="corner detection processes")
    q.add_argument("--no-progress", action="store_true", help="no progress bars")
    q.add_argument("--accept-implausible", action="store_true",
                   help="write a result without physical sense (a baseline beyond metres, "
                   "a hand-eye error beyond centimetres) instead of refusing it (exit 1)",
                   )  # fmt: skip


def add(sub: argparse._SubParsersAction) -> None:
    """Declare `calibrate` and its `stereo` and `system`."""
    p = sub.add_parser("calibrate", help="calibrate the stereo rig or the camera-to-arm extrinsics")
    p.set_defaults(run=lambda args: (p.print_help(), EXIT_USAGE)[1], parser=p)
    csub = p.add_subparsers(dest="calibrate_command", metavar="WHAT")

    s = csub.add_parser("stereo", help="intrinsics and relative pose from checkerboard pairs")
    s.add_argument("--left", required=True, help="glob of the left images (quote it)")
    s.add_argument("--right", required=True, help="glob of the right images (quote it)")
    _common(s)
    s.add_argument("--model", default="plumb_bob", choices=("plumb_bob", "rational_polynomial"),
                   help="lens distortion model (ROS camera_info's distortion_model)")  # fmt: skip
    s.add_argument("--k3", action="store_true", help="plumb_bob: estimate k3 too (no camchain)")
    s.add_argument("--fix-intrinsics", action="store_true",
                   help="stereo step keeps the per-camera intrinsics")  # fmt: skip
    s.add_argument("--housing", default="none", choices=("none", "flat"),
                   help="flat: cameras behind flat ports, also estimate the ports "
                   "(housing.yaml; docs/calibration.md)")  # fmt: skip
    s.add_argument("--air-calib", metavar="DIR", default=None,
                   help="--housing flat: the lenses' calibration folder, made in air "
                   "(default: estimated from the in-water views, with a warning)")  # fmt: skip
    s.add_argument("--port-thickness", type=types.positive, default=None, metavar="THICKNESS",
                   help="--housing flat: glass thickness [m] (0.010)")  # fmt: skip
    s.add_argument("--n-glass", type=types.positive, default=None,
                   help="--housing flat: glass refractive index (1.49, acrylic)")  # fmt: skip
    s.add_argument("--n-water", type=types.positive_or_fit, default=None, metavar="INDEX",
                   help="--housing flat: refractive index of the water, or 'fit' to estimate "
                   "it with the ports (needs --air-calib; 0.01 off biases the pose ~1 cm; "
                   "default: 1.335 held)")  # fmt: skip
    s.set_defaults(run=run_stereo, parser=s)

    y = csub.add_parser("system", help="camera pose in the arm base from a board on the wrist")
    y.add_argument("--images", required=True, help="glob of the (left) camera images (quote it)")
    _common(y)
    y.add_argument("--joints", help="joints.csv (image,q1..q7 [rad]) or .yaml per image")
    y.add_argument("--poses", help="file of 4x4 poses, one per image in sorted order")
    y.add_argument("--poses-convention", default="T_base_gripper",
                   choices=("T_base_gripper", "T_gripper_base"),
                   help="gripper pose in the base, or its inverse (robot_cali.txt)")  # fmt: skip
    y.add_argument("--poses-unit", default="m", choices=("m", "cm", "mm"),
                   help="unit of the translations in --poses")  # fmt: skip
    y.add_argument("--arrangement", default="eye-to-hand", choices=("eye-to-hand", "eye-in-hand"),
                   help="eye-to-hand: camera fixed, board on the wrist (MARIS)")  # fmt: skip
    y.add_argument("--method", default=None,
                   help="chain (needs --board-transform), tsai, park, horaud, andreff, daniilidis, "
                   "shah, li (default: chain with --board-transform, else park)")  # fmt: skip
    y.add_argument("--board-transform", help="text file, 4x4 board pose in the link [m]")
    y.add_argument("--calib", help="intrinsics: calibration folder or camchain.yaml "
                   "(default: calibrate them from these images)")  # fmt: skip
    y.add_argument("--link", default="arm_link_7", help="link holding the board")
    y.add_argument("--urdf", default=None, help="robot model (default: the packaged URDF)")
    y.add_argument("--no-refine", action="store_true", help="skip the reprojection refinement")
    y.set_defaults(run=run_system, parser=y)


def run_stereo(args: argparse.Namespace) -> int:
    """Calibrate the rig; print the summary."""
    from pipevision.calibration.corners import Board
    from pipevision.calibration.flat_port import PortConfig
    from pipevision.calibration.intrinsics import CalibConfig
    from pipevision.calibration.workflow import run_stereo as calibrate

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
    port_flags = {  # flag: (PortConfig field, value given or None)
        "--port-thickness": ("thickness_m", args.port_thickness),
        "--n-glass": ("n_glass", args.n_glass),
        "--n-water": ("n_water", args.n_water),
    }
    given = {flag: fv for flag, fv in port_flags.items() if fv[1] is not None}
    if args.housing != "flat" and (given or args.air_calib):
        flags = ["--air-calib"] * bool(args.air_calib) + list(given)
        raise UsageError(f"{', '.join(flags)}: only with --housing flat")
    if args.n_water == "fit" and not args.air_calib:
        raise UsageError("--n-water fit: needs the lenses from air (--air-calib DIR)")
    fields: dict[str, Any] = {k: (None if v == "fit" else v) for k, v in given.values()}
    port = PortConfig(**fields) if given else None
    _, summary = calibrate(
        args.left, args.right, board, args.out, config, progress=not args.no_progress,
        housing="flat" if args.housing == "flat" else None, air_calib=args.air_calib, port=port,
        accept_implausible=args.accept_implausible,
    )  # fmt: skip
    print(summary)
    return 0


def run_system(args: argparse.Namespace) -> int:
    """Calibrate the camera in the arm base; print the summary."""
    from pipevision.calibration.corners import Board
    from pipevision.calibration.intrinsics import CalibConfig
    from pipevision.calibration.system_calib import SystemConfig
    from pipevision.calibration.workflow import ArmInput
    from pipevision.calibration.workflow import run_system as calibrate

    config = SystemConfig(
        arrangement=args.arrangement,
        method=args.method or ("chain" if args.board_transform else "park"),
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
    _, summary = calibrate(
        args.images, arm, board, args.out, config, args.calib, args.board_transform,
        progress=not args.no_progress, accept_implausible=args.accept_implausible,
    )  # fmt: skip
    print(summary)
    return 0
