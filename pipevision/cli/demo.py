"""`pipevision demo`: one closed-loop grasp trial of the default scenario."""

from __future__ import annotations

import argparse

from pipevision.cli import args as types
from pipevision.errors import EXIT_FAILED_RUN


def add(sub: argparse._SubParsersAction) -> None:
    """Declare `demo`."""
    p = sub.add_parser("demo", help="one closed-loop grasp trial of the default scenario")
    p.add_argument("--out", type=types.out_dir, default="out/demo", help="recording folder")
    p.add_argument("--seed", type=types.seed, default=0, help="seed of the trial (0)")
    p.add_argument("--condition", default=None, choices=types.MISSION_CONDITIONS, metavar="NAME",
                   help="mission condition (default dvl_filtered_compensation): "
                   + types.MISSION_NAMES)  # fmt: skip
    p.add_argument("--scale", type=types.image_scale, default=0.5, help="of 1292x964: 1, 0.5, 0.25")
    p.add_argument(
        "--perception",
        default="pipeline",
        choices=("pipeline", "truth"),
        help="pipeline: the vision pipeline on the rendered pairs (default); truth: the "
        "renderer's truth plus noise",
    )
    p.add_argument("--no-record", action="store_true", help="no rerun recording")
    p.add_argument(
        "--processes",
        action="store_true",
        help="run the grasp as three processes on loopback (`sim plant`, `stream sim:`, "
        "`control`), their output merged; writes OUT/processes.json and a recording of each "
        "link's latency (OUT/processes.rrd)",
    )
    p.add_argument(
        "--rate",
        type=types.positive,
        default=None,
        help="--processes: plant seconds per wall second (default 0.25: vision and control keep "
        "up on a loaded machine)",
    )
    p.set_defaults(run=run, parser=p)


_RATE = 0.25  # --processes: plant seconds per wall second


def run(args: argparse.Namespace) -> int:
    """Run the trial; exit 1 when it did not grasp."""
    from pipevision.errors import UsageError
    from pipevision.mission.conditions import DEFAULT_CONDITION, mission_condition
    from pipevision.mission.trial import TrialConfig
    from pipevision.runs.demo import run_demo

    if args.rate is not None and not args.processes:
        raise UsageError(
            "--rate paces the three processes of --processes; without it the trial runs in "
            "one process as fast as it can: add --processes or leave out --rate"
        )
    if args.processes:
        from pipevision.runs.processes import run_demo_processes

        if args.perception != "pipeline":
            raise UsageError(
                "--processes runs the vision pipeline in its own process: leave out "
                f"--perception {args.perception}"
            )
        condition = mission_condition(args.condition or DEFAULT_CONDITION).name
        TrialConfig(seed=args.seed, image_scale=args.scale)  # ConfigError before starting
        text, success = run_demo_processes(
            args.out,
            args.seed,
            args.scale,
            condition,
            args.rate or _RATE,
            record=not args.no_record,
        )
        print(text)
        return 0 if success else EXIT_FAILED_RUN
    out = run_demo(
        args.out,
        args.condition or DEFAULT_CONDITION,
        args.seed,
        args.scale,
        args.perception,
        record=not args.no_record,
    )
    print(out.summary)
    return 0 if out.result.success else EXIT_FAILED_RUN
