"""The `pipevision` command: argument parsing only; the work is done by library functions.

Each subcommand has an `_add_<name>` function that declares its arguments and a
`_run_<name>` function that calls the library and prints the result.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence

import numpy as np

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


def _vector(text: str, n: int, what: str) -> np.ndarray:
    try:
        v = np.array([float(x) for x in text.replace(" ", "").split(",")])
    except ValueError:
        raise argparse.ArgumentTypeError(f"{what}: expected {n} comma-separated numbers") from None
    if v.shape != (n,) or not np.all(np.isfinite(v)):
        raise argparse.ArgumentTypeError(
            f"{what}: expected {n} comma-separated numbers, got {text!r}"
        )
    return v


def _add_detect(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("detect", help="find the pipe in one stereo pair (poses in the left camera)")
    p.add_argument("--calib", required=True, help="calibration folder (left.yaml/right.yaml)")
    p.add_argument("left", help="left image file")
    p.add_argument("right", help="right image file")
    p.add_argument(
        "--gravity",
        type=lambda t: _vector(t, 3, "--gravity"),
        help="gravity direction in the left camera frame, gx,gy,gz (gives T_cam_pipe)",
    )
    p.add_argument(
        "--joints",
        type=lambda t: _vector(t, 7, "--joints"),
        help="arm joint angles q1,...,q7 [rad] (masks the arm)",
    )
    p.add_argument("--radius", type=float, default=0.05, help="pipe radius [m] (0.05)")
    p.add_argument("--length", type=float, default=1.0, help="pipe length [m] (1.0)")
    p.add_argument("--json", action="store_true", help="print the JSON object")
    p.add_argument("--rerun", default=None, metavar="TARGET", help="also log to FILE.rrd or 'web'")
    p.set_defaults(run=_run_detect)


def _run_detect(args: argparse.Namespace) -> int:
    from pipevision.io.images import read_bgr
    from pipevision.vision.frame import StereoFrame
    from pipevision.vision.pipeline import Pipeline, PipelineConfig
    from pipevision.vision.pose.pipe_frame import PipeFrameConfig

    cfg = PipelineConfig(radius_m=args.radius, frames=PipeFrameConfig(length_m=args.length))
    pipeline = Pipeline.from_calib(args.calib, cfg)
    frame = StereoFrame(
        read_bgr(args.left), read_bgr(args.right), 0, q_arm=args.joints, gravity_cam=args.gravity,
        source=str(args.left),
    )  # fmt: skip
    det = pipeline.process(frame)
    if args.rerun:
        from pipevision.io.rerun_log import RerunLogger, detection_overlays

        logger = RerunLogger(args.rerun, rig=pipeline.rig)
        masks, lines = detection_overlays(det, frame.left.shape[:2])
        logger.log_frame(frame, det.to_json(), masks=masks, lines=lines or None)
        print(f"rerun: {logger.url or args.rerun}", file=sys.stderr)
    if args.json:
        print(json.dumps(det.to_json()))
    else:
        print(format_detection(det.to_json()))
    return 0


def format_detection(doc: dict) -> str:
    """A short human summary of a `detect --json` object."""
    diag = doc["diagnostics"]
    if not doc["detected"]:
        return f"no pipe: {diag['failed_stage']} stage: {diag['reason']}"

    def v(x: list[float] | None) -> str:
        return "-" if x is None else "(" + ", ".join(f"{c:+.3f}" for c in x) + ")"

    lines = [
        f"pipe axis through {v(doc['axis_point'])} m, direction {v(doc['axis_dir'])} "
        f"(cameras: {diag['axis']['cameras']}, {diag['axis']['planes']} planes)",
        f"end point {v(doc['end_point'])} m" if doc["end_point"] else "no end seen",
        "T_cam_pipe: "
        + ("given (--json prints it)" if doc["T_cam_pipe"] else diag.get("frames", "-")),
        f"time {diag['times_ms']['total']:.1f} ms",
    ]
    return "\n".join(lines)


def _add_demo(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("demo", help="one closed-loop grasp trial of the default scenario")
    p.add_argument("--out", default="out/demo", help="output folder of the recording (created)")
    p.add_argument("--seed", type=int, default=0, help="seed of the trial (0)")
    p.add_argument("--condition", default=None, help="(default dvl_filtered_compensation)")
    p.add_argument("--scale", type=float, default=0.5, help="image scale of 1292x964 (0.5)")
    p.add_argument("--perception", default="auto", choices=("auto", "truth", "pipeline"))
    p.add_argument("--no-record", action="store_true", help="no rerun recording")
    p.set_defaults(run=_run_demo)


def _run_demo(args: argparse.Namespace) -> int:
    from pipevision.mission.conditions import DEFAULT_CONDITION
    from pipevision.mission.demo import run_demo

    print(
        run_demo(
            args.out,
            args.condition or DEFAULT_CONDITION,
            args.seed,
            args.scale,
            args.perception,
            record=not args.no_record,
        )
    )
    return 0


def _add_sim(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("sim", help="closed-loop grasp trials and campaigns (Table I)")
    p.set_defaults(run=lambda args: (p.print_help(), 2)[1])
    ssub = p.add_subparsers(dest="sim_command", metavar="WHAT")

    def common(q: argparse.ArgumentParser) -> None:
        q.add_argument("--scale", type=float, default=0.125, help="image scale (0.125: 162x120)")
        q.add_argument("--perception", default="truth", choices=("truth", "pipeline"))
        q.add_argument("--vision-rate", type=float, default=10.0, help="stereo pairs per s (10)")

    t = ssub.add_parser("trial", help="one trial, its result and optionally a recording")
    t.add_argument("--condition", default="dvl_filtered_compensation")
    t.add_argument("--seed", type=int, default=0)
    t.add_argument("--rerun", "--record", dest="record", default=None, metavar="FILE.rrd",
                   help="write the trial's rerun recording to this .rrd")  # fmt: skip
    common(t)
    t.set_defaults(run=_run_sim_trial)
    c = ssub.add_parser("campaign", help="N seeded trials per condition, CSV + table + plot")
    c.add_argument("--conditions", default="all", help="comma-separated names, or all")
    c.add_argument("--n", type=int, default=20, help="trials per condition (20)")
    c.add_argument("--seed", type=int, default=0, help="seed of trial 0 (trial i: seed + i)")
    c.add_argument("--workers", type=int, default=2, help="worker processes (2)")
    c.add_argument("--out", default="out/campaign", help="output folder (created)")
    common(c)
    c.set_defaults(run=_run_sim_campaign)


def _run_sim_trial(args: argparse.Namespace) -> int:
    from pipevision.mission.loop import closed_loop
    from pipevision.mission.recording import TrialRecorder
    from pipevision.mission.trial import TrialConfig

    config = TrialConfig(seed=args.seed, image_scale=args.scale, perception=args.perception,
                         vision_rate_hz=args.vision_rate)  # fmt: skip
    recorder = TrialRecorder(args.record) if args.record else None
    result = closed_loop(args.condition, config, recorder=recorder)
    print(result.summary())
    if recorder is not None:
        print(f"recording: {result.recording}")
    return 0 if result.success else 3


def _run_sim_campaign(args: argparse.Namespace) -> int:
    from pipevision.mission.campaign import run_campaign
    from pipevision.mission.conditions import CONDITIONS
    from pipevision.mission.trial import TrialConfig

    names = list(CONDITIONS) if args.conditions == "all" else args.conditions.split(",")
    config = TrialConfig(image_scale=args.scale, perception=args.perception,
                         vision_rate_hz=args.vision_rate)  # fmt: skip

    def progress(i: int, n: int, r: object) -> None:
        print(f"[{i}/{n}] {r.condition} seed {r.seed}: {r.summary()}", flush=True)  # type: ignore[attr-defined]

    out = run_campaign(args.out, names, args.n, args.seed, args.workers, config, progress)
    print(out.table)
    print(f"wall {out.wall_s / 60:.1f} min; {out.csv_path}, {out.table_path}, {out.plot_path}")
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


def _add_topic_arguments(p: argparse.ArgumentParser) -> None:
    for name, what in (
        ("left", "left image topic (Image or CompressedImage)"),
        ("right", "right image topic"),
        ("left-info", "left camera_info topic"),
        ("right-info", "right camera_info topic"),
        ("joints", "sensor_msgs/JointState topic"),
        ("imu", "sensor_msgs/Imu topic"),
    ):
        p.add_argument(f"--{name}", metavar="TOPIC", help=f"{what} (default: found by convention)")
    p.add_argument("--tolerance-ms", type=float, default=5.0, help="left/right stamp tolerance")
    p.add_argument(
        "--imu-frame",
        default="vehicle",
        choices=("cam", "vehicle", "vehicle_flu"),
        help="axes of the IMU: cam, vehicle (x fwd, y stbd, z down) or vehicle_flu (ROS FLU)",
    )
    p.add_argument(
        "--processor",
        metavar="MODULE:FUNCTION",
        help="factory(calib_dir) -> processor "
        "(default: pipevision.vision.pipeline.Pipeline.from_calib)",
    )


def _topic_overrides(args: argparse.Namespace) -> tuple[tuple[str, str], ...]:
    names = ("left", "right", "left_info", "right_info", "joints", "imu")
    return tuple((n, getattr(args, n)) for n in names if getattr(args, n) is not None)


def _add_process_bag(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("process-bag", help="ROS 1 / ROS 2 bags -> pipe poses (rows + pose bag)")
    p.add_argument("bags", nargs="+", metavar="BAG", help=".bag files or ROS 2 bag folders")
    p.add_argument("--calib", default=None, help="calibration folder (default: camera_info)")
    p.add_argument("--out", required=True, help="output folder (created)")
    p.add_argument("--format", default="jsonl", choices=("jsonl", "csv"), help="row file format")
    p.add_argument("--workers", type=int, default=1, help="bags processed in parallel")
    p.add_argument("--no-resume", action="store_true", help="start afresh, ignore earlier rows")
    p.add_argument("--rerun", action="store_true", help="also write OUT/<bag>.rrd")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    _add_topic_arguments(p)
    p.set_defaults(run=_run_process_bag)


def _run_process_bag(args: argparse.Namespace) -> int:
    from pathlib import Path

    from pipevision.io.bags import BagConfig
    from pipevision.io.process_bag import (
        ProcessBagConfig,
        format_reports,
        load_factory,
        process_bags,
    )

    cfg = ProcessBagConfig(
        out_dir=Path(args.out),
        calib=Path(args.calib) if args.calib else None,
        results_format=args.format,
        resume=not args.no_resume,
        bag=BagConfig(tolerance_s=args.tolerance_ms * 1e-3),
        imu_frame=args.imu_frame,
        topics=_topic_overrides(args),
        rerun=args.rerun,
    )
    factory = load_factory(args.processor)
    reports = process_bags(
        args.bags, factory, cfg, workers=args.workers, show_progress=not args.no_progress
    )
    print(format_reports(reports))
    return 0 if all(r.complete for r in reports) else 1


def _add_stream(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("stream", help="run the pipeline on a source and publish poses (ZeroMQ)")
    p.add_argument("source", help="'render', a bag (.bag or ROS 2 folder) or an image folder")
    p.add_argument("--calib", default=None, help="calibration folder (render: the rendered rig)")
    p.add_argument("--endpoint", default="tcp://127.0.0.1:5556", help="ZeroMQ endpoint to bind")
    p.add_argument("--realtime", action="store_true", help="pace frames by their stamps")
    p.add_argument("--max-frames", type=int, default=None, help="stop after this many frames")
    p.add_argument("--max-age", type=float, default=0.5, help="poses older than this are stale [s]")
    p.add_argument(
        "--start-delay", type=float, default=0.5, help="time for subscribers to join [s]"
    )
    p.add_argument("--n", type=int, default=100, help="render: number of frames")
    p.add_argument("--seed", type=int, default=0, help="render: scene seed")
    p.add_argument("--condition", default="clear", help="render: water condition")
    p.add_argument("--scale", type=float, default=0.5, help="render: image scale of calib/sim")
    p.add_argument("--rerun", default=None, metavar="TARGET", help="FILE.rrd, 'web' or a URL")
    _add_topic_arguments(p)
    p.set_defaults(run=_run_stream)


def _run_stream(args: argparse.Namespace) -> int:
    import tempfile
    import time
    from pathlib import Path
    from typing import Any

    from pipevision.io.process_bag import load_factory
    from pipevision.io.stream import PosePublisher
    from pipevision.io.stream_run import is_bag, open_source, run_stream

    factory = load_factory(args.processor)
    kwargs: dict = {}
    if args.source == "render":
        kwargs = {"n": args.n, "seed": args.seed, "condition": args.condition, "arm": "reach"}
        kwargs["scale"] = args.scale
    elif is_bag(args.source):
        from pipevision.io.bags import BagConfig

        kwargs = {"config": BagConfig(tolerance_s=args.tolerance_ms * 1e-3)}
        kwargs["topics"] = dict(_topic_overrides(args))
    source = open_source(args.source, **kwargs)
    with tempfile.TemporaryDirectory() as tmp:
        calib = args.calib
        if calib is None and args.source == "render":
            from pipevision.calib_files import save_stereo

            save_stereo(source.rig, tmp)  # type: ignore[attr-defined]
            calib = tmp
        if calib is None:
            raise PipevisionError(f"stream {args.source}: pass --calib DIR")
        if is_bag(args.source):
            from pipevision.io.process_bag import bag_imu_rotation

            R = bag_imu_rotation(source, args.imu_frame, Path(calib))  # type: ignore[arg-type]
            source.R_cam_imu = R  # type: ignore[attr-defined]
        process = factory(Path(calib))
        logger = None
        if args.rerun:
            from pipevision.calib_files import load_stereo
            from pipevision.io.rerun_log import RerunLogger

            logger = RerunLogger(args.rerun, rig=load_stereo(calib))
            if logger.url:
                print(f"rerun: {logger.url}")
        truths = getattr(source, "truths", None)

        def on_result(frame: Any, result: dict) -> None:
            if logger is not None:
                from pipevision.io.rerun_log import detection_overlays

                truth = truths.get(frame.stamp_ns) if truths is not None else None
                raw = getattr(process, "last", None)
                masks, lines = detection_overlays(raw, frame.left.shape[:2])
                logger.log_frame(frame, result, truth=truth, masks=masks, lines=lines or None)

        with PosePublisher(args.endpoint, max_age_s=args.max_age) as pub:
            print(f"publishing poses on {pub.endpoint}", flush=True)
            time.sleep(args.start_delay)
            stats = run_stream(
                source,
                process,
                pub,
                realtime=args.realtime,
                max_frames=args.max_frames,
                on_result=on_result,
            )
        if logger is not None:
            logger.close()
    print(
        f"{stats.frames} frames, {stats.valid} poses, {stats.stale} stale, "
        f"{stats.rate_hz:.1f} Hz, latency median {stats.latency_median_s * 1e3:.1f} ms "
        f"(p95 {stats.latency_p95_s * 1e3:.1f} ms)"
    )
    return 0


def _add_view(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("view", help="open a saved rerun recording (.rrd)")
    p.add_argument("file", help="the .rrd file")
    p.add_argument("--web", action="store_true", help="serve a web viewer instead of a window")
    p.add_argument("--port", type=int, default=None, help="web viewer port")
    p.add_argument("--host", default="127.0.0.1", help="bind address (0.0.0.0: the network)")
    p.add_argument("--verify", action="store_true", help="only check it (rerun rrd verify)")
    p.set_defaults(run=_run_view)


def _run_view(args: argparse.Namespace) -> int:
    from pipevision.io.rerun_view import verify_recording, view_recording

    if args.verify:
        ok, text = verify_recording(args.file)
        print(text.splitlines()[-1] if text else ("ok" if ok else "failed"))
        return 0 if ok else 1
    return view_recording(args.file, web=args.web, port=args.port, host=args.host)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the `pipevision` command, with every subcommand."""
    parser = argparse.ArgumentParser(
        prog="pipevision",
        description="Stereo vision and task-priority control for underwater pipe grasping.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for add in (
        _add_render,
        _add_detect,
        _add_demo,
        _add_sim,
        _add_calibrate,
        _add_process_bag,
        _add_stream,
        _add_view,
    ):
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
