"""`pipevision sim trial|campaign`: closed-loop grasp trials and campaigns (Table I)."""

from __future__ import annotations

import argparse
from typing import TYPE_CHECKING, Any

from pipevision.cli import args as types
from pipevision.errors import EXIT_FAILED_RUN, EXIT_USAGE

if TYPE_CHECKING:
    from pipevision.mission.trial import TrialConfig


def add(sub: argparse._SubParsersAction) -> None:
    """Declare `sim` and its `trial` and `campaign`."""
    p = sub.add_parser("sim", help="closed-loop grasp trials and campaigns (Table I)")
    p.set_defaults(run=lambda args: (p.print_help(), EXIT_USAGE)[1], parser=p)
    ssub = p.add_subparsers(dest="sim_command", metavar="WHAT")

    def common(q: argparse.ArgumentParser) -> None:
        q.add_argument("--scale", type=types.positive, default=0.125, help="0.125: 162x120")
        q.add_argument("--perception", default="truth", choices=("truth", "pipeline"))
        q.add_argument(
            "--vision-rate", type=types.positive, default=10.0, help="stereo pairs per s (10)"
        )
        q.add_argument("--start", choices=("survey", "over_pipe"), default=None,
                       help="survey: transect towards the pipe; over_pipe: placed above it "
                       "(default: the condition's own)")  # fmt: skip
        q.add_argument("--end-at-grasp", action="store_true",
                       help="success once the pipe is held (no lift and transport)")  # fmt: skip

    t = ssub.add_parser("trial", help="one trial, its result and optionally a recording")
    t.add_argument("--condition", default="dvl_filtered_compensation")
    t.add_argument("--seed", type=types.seed, default=0)
    t.add_argument("--scheme", default="icat",
                   help="control scheme: icat, sequential, no_activations or single_tpik "
                   "(docs/mission.md, control schemes)")  # fmt: skip
    t.add_argument("--rerun", "--record", dest="record", default=None, metavar="FILE.rrd",
                   help="write the trial's rerun recording to this .rrd")  # fmt: skip
    common(t)
    t.set_defaults(run=run_trial, parser=t)
    c = ssub.add_parser("campaign", help="N seeded trials per condition, CSV + table + plot")
    c.add_argument("--conditions", default="all", help="comma-separated names, or all")
    c.add_argument("--schemes", default="icat",
                   help="comma-separated control schemes, or all; each runs the same seeds "
                   "(icat)")  # fmt: skip
    c.add_argument("--n", type=types.count, default=20, help="trials per condition (20)")
    c.add_argument("--seed", type=types.seed, default=0, help="seed of trial 0 (trial i: seed + i)")
    c.add_argument("--workers", type=types.count, default=None,
                   help="local worker processes on this machine (2)")  # fmt: skip
    c.add_argument("--scheduler", type=types.scheduler_address, default=None,
                   metavar="tcp://HOST:PORT",
                   help="run the trials on this Dask scheduler's workers instead "
                   "(docs/scale-out.md)")  # fmt: skip
    c.add_argument("--out", type=types.out_dir, default="out/campaign",
                   help="output folder; a rerun with the same settings resumes the campaign "
                   "there")  # fmt: skip
    c.add_argument("--no-resume", action="store_true",
                   help="start afresh: drop the trials already in OUT/campaign.csv")  # fmt: skip
    c.add_argument("--no-progress", action="store_true", help="no progress bar")
    common(c)
    c.set_defaults(run=run_campaign, parser=c)


def _config(args: argparse.Namespace, seed: int = 0) -> TrialConfig:
    from pipevision.mission.trial import TrialConfig

    return TrialConfig(
        seed=seed, image_scale=args.scale, perception=args.perception,
        vision_rate_hz=args.vision_rate, scheme=getattr(args, "scheme", "icat"),
        end_at_grasp=args.end_at_grasp,
    )  # fmt: skip


def _condition(name: str, start: str | None) -> Any:
    """`name`, or its condition started as `start` says (renamed NAME_over_pipe etc.)."""
    import dataclasses

    from pipevision.mission.conditions import get_condition

    if start is None:
        return name
    cond = get_condition(name)
    if start == cond.start:
        return name
    return dataclasses.replace(cond, name=f"{cond.name}_{start}", start=start)


def _schemes(text: str) -> list[str]:
    """The schemes of `--schemes` (all: every one); ConfigError naming an unknown one."""
    from pipevision.mission.schemes import SCHEMES, check_scheme

    names = list(SCHEMES) if text == "all" else [x.strip() for x in text.split(",") if x.strip()]
    return [check_scheme(x) for x in names]


def run_trial(args: argparse.Namespace) -> int:
    """One trial; exit 1 when it did not grasp."""
    from pipevision.mission.loop import closed_loop
    from pipevision.mission.recording import TrialRecorder

    config = _config(args, seed=args.seed)
    recorder = TrialRecorder(args.record) if args.record else None
    result = closed_loop(_condition(args.condition, args.start), config, recorder=recorder)
    print(result.summary())
    if recorder is not None:
        print(f"recording: {result.recording}")
    return 0 if result.success else EXIT_FAILED_RUN


def run_campaign(args: argparse.Namespace) -> int:
    """The campaign; prints the table and the files written."""
    from tqdm import tqdm

    from pipevision.errors import UsageError
    from pipevision.mission.campaign import run_campaign as campaign
    from pipevision.mission.conditions import CONDITIONS
    from pipevision.mission.trial import TrialResult

    if args.scheduler is not None and args.workers is not None:
        raise UsageError(
            "--workers N runs local processes, --scheduler the cluster's workers: give one"
        )
    names = list(CONDITIONS) if args.conditions == "all" else args.conditions.split(",")
    conds = [_condition(name, args.start) for name in names]

    def progress(i: int, n: int, r: TrialResult) -> None:
        tqdm.write(f"[{i}/{n}] {r.condition} seed {r.seed}: {r.summary()}")

    out = campaign(
        args.out, conds, args.n, args.seed, 2 if args.workers is None else args.workers,
        _config(args), progress, schemes=_schemes(args.schemes), scheduler=args.scheduler,
        resume=not args.no_resume, show_progress=not args.no_progress,
    )  # fmt: skip
    print(out.table)
    print(f"wall {out.wall_s / 60:.1f} min; {out.csv_path}, {out.table_path}, {out.plot_path}")
    return 0
