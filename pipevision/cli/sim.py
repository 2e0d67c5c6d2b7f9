"""`pipevision sim trial|campaign|plant`: grasp trials, campaigns (Table I), the plant process."""

from __future__ import annotations

import argparse
from typing import TYPE_CHECKING

from pipevision.cli import args as types
from pipevision.errors import EXIT_FAILED_RUN, EXIT_USAGE, ConfigError

if TYPE_CHECKING:
    from pipevision.mission.trial import TrialConfig


def add(sub: argparse._SubParsersAction) -> None:
    """Declare `sim` and its `trial` and `campaign`."""
    p = sub.add_parser("sim", help="closed-loop grasp trials and campaigns (Table I)")
    p.set_defaults(run=lambda args: (p.print_help(), EXIT_USAGE)[1], parser=p)
    ssub = p.add_subparsers(dest="sim_command", metavar="WHAT")

    def common(q: argparse.ArgumentParser) -> None:
        q.add_argument("--scale", type=types.image_scale, default=0.125, help="0.125: 162x120")
        q.add_argument("--perception", default="truth", choices=("truth", "pipeline"),
                       help="truth: the renderer's pipe pose with noise; pipeline: the vision "
                       "pipeline on rendered pairs")  # fmt: skip
        q.add_argument(
            "--vision-rate", type=types.positive, default=10.0, help="stereo pairs per s"
        )
        q.add_argument("--start", choices=("survey", "over_pipe"), default=None,
                       help="survey: transect towards the pipe; over_pipe: placed above it "
                       "(default: the condition's own)")  # fmt: skip
        q.add_argument("--end-at-grasp", action="store_true",
                       help="success once the pipe is held (no lift and transport)")  # fmt: skip

    t = ssub.add_parser("trial", help="one trial, its result and optionally a recording")
    t.add_argument("--condition", default="dvl_filtered_compensation", metavar="NAME",
                   choices=types.MISSION_CONDITIONS,
                   help=f"mission condition (Table I): {types.MISSION_NAMES}")  # fmt: skip
    t.add_argument("--seed", type=types.seed, default=0, help="seed of the world and noise")
    t.add_argument("--scheme", default="icat",
                   help="control scheme: icat, sequential, no_activations or single_tpik "
                   "(docs/mission.md, control schemes)")  # fmt: skip
    t.add_argument("--rerun", "--record", dest="record", default=None, metavar="TARGET",
                   type=types.rerun_target,
                   help="log the trial to rerun: FILE.rrd, web (a viewer served here) or a "
                   "rerun+http:// viewer URL")  # fmt: skip
    common(t)
    t.set_defaults(run=run_trial, parser=t)
    c = ssub.add_parser("campaign", help="N seeded trials per condition, CSV + table + plot")
    c.add_argument("--conditions", default="all", metavar="NAMES",
                   help="comma-separated mission conditions, or all: "
                   + types.MISSION_NAMES)  # fmt: skip
    c.add_argument(
        "--schemes",
        default="icat",
        help="comma-separated control schemes, or all; each runs the same seeds",
    )
    c.add_argument(
        "--n",
        default=20,
        help="trials per condition",
        type=types.at_most(types.count, 100_000, "trials of a few seconds each"),
    )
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
    add_plant(ssub)


def add_plant(ssub: argparse._SubParsersAction) -> None:
    """Declare `sim plant`: the simulated plant and renderer as a process."""
    q = ssub.add_parser(
        "plant",
        help="the simulated vehicle, arm and renderer as a process: robot state and stereo "
        "frames out, references in (ZeroMQ)",
        description="Publish robot state (50 Hz) and rendered stereo frames (10 Hz, read by "
        "`pipevision stream sim:ENDPOINT`) on --bind, apply the references of --refs, and hold "
        "station (zero references) when they are older than --refs-max-age. Runs until SIGTERM "
        "or --duration; prints JSON lines: {'state': ENDPOINT}, then {'summary': ...}.",
    )
    q.add_argument("--bind", type=types.endpoint, required=True, metavar="ENDPOINT",
                   help="where to bind the state and frame publisher: tcp://HOST:PORT (* for a "
                   "free port) or ipc://PATH")  # fmt: skip
    q.add_argument("--refs", type=types.connect_endpoint, required=True, metavar="ENDPOINT",
                   help="the controller's references to connect to (`pipevision control "
                   "--bind`)")  # fmt: skip
    q.add_argument("--condition", default=None, choices=types.MISSION_CONDITIONS, metavar="NAME",
                   help="mission condition (default dvl_filtered_compensation): "
                   + types.MISSION_NAMES)  # fmt: skip
    q.add_argument("--seed", type=types.seed, default=0, help="seed of the world and noise")
    q.add_argument("--scale", type=types.image_scale, default=0.5,
                   help="rendered image scale of 1292x964: 1, 0.5, 0.25, 0.125")  # fmt: skip
    q.add_argument(
        "--start",
        choices=("survey", "over_pipe"),
        default=None,
        help="survey or over_pipe, as the controller's (default: the condition's)",
    )
    q.add_argument("--rate", type=types.positive, default=1.0,
                   help="plant seconds per wall second (1: real time; below 1 when vision and "
                   "control cannot keep up)")  # fmt: skip
    q.add_argument("--duration", type=types.positive, default=600.0,
                   help="stop after this much plant time [s]")  # fmt: skip
    q.add_argument("--refs-max-age", type=types.positive, default=0.2,
                   help="references older than this (wall) are replaced by zero: station "
                   "keeping [s]")  # fmt: skip
    q.add_argument("--truth-poses", type=types.endpoint, default=None, metavar="ENDPOINT",
                   help="also publish the renderer's truth (plus noise) as poses here, for "
                   "tests without a vision process")  # fmt: skip
    q.set_defaults(run=run_plant, parser=q)


def _config(args: argparse.Namespace, seed: int = 0) -> TrialConfig:
    from pipevision.mission.trial import TrialConfig

    return TrialConfig(
        seed=seed, image_scale=args.scale, perception=args.perception,
        vision_rate_hz=args.vision_rate, scheme=getattr(args, "scheme", "icat"),
        end_at_grasp=args.end_at_grasp,
    )  # fmt: skip


def _schemes(text: str) -> list[str]:
    """The schemes of `--schemes` (all: every one); ConfigError naming an unknown one."""
    from pipevision.mission.schemes import SCHEMES, check_scheme

    names = list(SCHEMES) if text == "all" else [x.strip() for x in text.split(",") if x.strip()]
    if not names:
        raise ConfigError(f"--schemes names no scheme: give one or more of {', '.join(SCHEMES)}")
    return [check_scheme(x) for x in names]


def run_trial(args: argparse.Namespace) -> int:
    """One trial; exit 1 when it did not grasp."""
    from pipevision.mission.conditions import started
    from pipevision.mission.loop import closed_loop
    from pipevision.mission.recording import TrialRecorder

    config = _config(args, seed=args.seed)
    if args.record and args.record.endswith(".rrd"):
        from pathlib import Path

        from pipevision.runs.detect_files import check_rerun_file

        check_rerun_file(Path(args.record))
    recorder = TrialRecorder(args.record) if args.record else None
    result = closed_loop(started(args.condition, args.start), config, recorder=recorder)
    print(result.summary())
    if recorder is not None:
        print(f"recording: {result.recording}")
    return 0 if result.success else EXIT_FAILED_RUN


def run_campaign(args: argparse.Namespace) -> int:
    """The campaign; prints the table and the files written."""
    from tqdm import tqdm

    from pipevision.errors import UsageError
    from pipevision.mission.conditions import MISSION_CONDITIONS, started
    from pipevision.mission.trial import TrialResult
    from pipevision.runs.campaign import run_campaign as campaign

    if args.scheduler is not None and args.workers is not None:
        raise UsageError(
            "--workers N runs local processes, --scheduler the cluster's workers: give one"
        )
    names = list(MISSION_CONDITIONS) if args.conditions == "all" else args.conditions.split(",")
    conds = [started(name, args.start) for name in names]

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


def run_plant(args: argparse.Namespace) -> int:
    """Run the plant until SIGTERM/SIGINT or --duration."""
    from pipevision.mission.conditions import DEFAULT_CONDITION, mission_condition, started
    from pipevision.mission.plant_process import PlantProcessConfig
    from pipevision.mission.plant_process import run_plant as plant
    from pipevision.mission.trial import TrialConfig

    condition = started(mission_condition(args.condition or DEFAULT_CONDITION).name, args.start)
    config = PlantProcessConfig(
        rate=args.rate, refs_max_age_s=args.refs_max_age, duration_s=args.duration
    )
    trial = TrialConfig(seed=args.seed, image_scale=args.scale)
    plant(args.bind, args.refs, condition, trial, config, args.truth_poses)
    return 0
