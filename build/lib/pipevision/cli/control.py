"""`pipevision control`: the control adapter as a process: poses and state in, references out."""

from __future__ import annotations

import argparse

from pipevision.cli import args as types
from pipevision.errors import EXIT_FAILED_RUN


def add(sub: argparse._SubParsersAction) -> None:
    """Declare `control`."""
    p = sub.add_parser(
        "control",
        help="the mission supervisor and the two TPIKs on a pose stream and robot state "
        "(ZeroMQ), publishing references",
        description="Subscribe to the poses (`pipevision stream`) and the robot state "
        "(`pipevision sim plant` or a vehicle), run the supervisor, TPIK 1 (vehicle, 10 Hz) "
        "and TPIK 2 (arm, 50 Hz) and publish references until the mission ends. Prints JSON "
        "lines: {'refs': ENDPOINT}, {'progress': ...}, {'summary': ...} (docs/io.md).",
    )
    p.add_argument(
        "--poses",
        type=types.connect_endpoint,
        required=True,
        metavar="ENDPOINT",
        help="the pose publisher to connect to (`pipevision stream --endpoint`)",
    )
    p.add_argument(
        "--state",
        type=types.connect_endpoint,
        required=True,
        metavar="ENDPOINT",
        help="the robot state publisher to connect to (`pipevision sim plant --bind`)",
    )
    p.add_argument(
        "--bind",
        type=types.endpoint,
        required=True,
        metavar="ENDPOINT",
        help="where to bind the references publisher: tcp://HOST:PORT (* for a free "
        "port) or ipc://PATH",
    )
    p.add_argument(
        "--condition",
        default=None,
        choices=types.MISSION_CONDITIONS,
        metavar="NAME",
        help="mission condition, as the plant's (default dvl_filtered_compensation): "
        + types.MISSION_NAMES,
    )
    p.add_argument("--seed", type=types.seed, default=0, help="seed of the trial, as the plant's")
    p.add_argument(
        "--scale",
        type=types.image_scale,
        default=0.5,
        help="image scale of the poses' camera, as the plant's",
    )
    p.add_argument(
        "--start",
        choices=("survey", "over_pipe"),
        default=None,
        help="survey or over_pipe, as the plant's (default: the condition's)",
    )
    p.add_argument(
        "--end-at-grasp",
        action="store_true",
        help="success once the pipe is held (no lift and transport)",
    )
    p.add_argument(
        "--stale-abort",
        type=types.positive,
        default=3.0,
        help="poses stale this long in a vision phase: abort safely [s]",
    )
    p.add_argument(
        "--pose-max-age",
        type=types.positive,
        default=0.5,
        help="poses older than this are stale: hold the vehicle and arm [s]",
    )
    p.set_defaults(run=run, parser=p)


def run(args: argparse.Namespace) -> int:
    """Run the adapter until the mission ends; exit 1 when it did not grasp."""
    from pipevision.mission.adapter import AdapterConfig, run_control
    from pipevision.mission.conditions import DEFAULT_CONDITION, get_condition, started
    from pipevision.mission.trial import TrialConfig

    condition = started(get_condition(args.condition or DEFAULT_CONDITION).name, args.start)
    trial = TrialConfig(seed=args.seed, image_scale=args.scale, end_at_grasp=args.end_at_grasp)
    config = AdapterConfig(stale_abort_s=args.stale_abort, pose_max_age_s=args.pose_max_age)
    summary = run_control(args.poses, args.state, args.bind, condition, trial, config)
    return 0 if summary["success"] else EXIT_FAILED_RUN
