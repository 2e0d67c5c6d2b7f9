"""Experiment campaigns: N seeded trials per condition in worker processes, CSV, table, plot.

Trial i of every condition uses seed `seed + i`, so conditions are compared on the same pools
(start pose, pipe pose, current and noise streams) wherever their start kind allows it; with
several control `schemes` (`pipevision.mission.schemes`) every scheme runs the same seeds.
"""

from __future__ import annotations

import csv
import math
import time
from collections import Counter
from collections.abc import Callable, Generator, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, fields
from multiprocessing import get_context
from pathlib import Path
from typing import Any

import numpy as np

from pipevision.errors import ConfigError
from pipevision.mission.conditions import CONDITIONS, MissionCondition, get_condition
from pipevision.mission.schemes import check_scheme
from pipevision.mission.trial import TrialConfig, TrialResult

#: The paper's Table I success rates for the conditions that mirror its campaigns.
PAPER_RATES = {
    "bad_visibility_manual": 4 / 16,
    "no_dvl_no_compensation": 4 / 13,
    "dvl_filtered_compensation": 12 / 17,
}


@dataclass(frozen=True)
class CampaignOutput:
    """Where a campaign's results went, and its summary table."""

    results: tuple[TrialResult, ...]
    csv_path: Path
    table_path: Path
    plot_path: Path
    table: str  # Markdown summary table
    wall_s: float


def _run_one(condition: str | MissionCondition, config: TrialConfig) -> TrialResult:
    """Worker entry point: one trial (imports inside: spawned processes start empty)."""
    from pipevision.mission.loop import closed_loop

    return closed_loop(condition, config)


def wilson(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """Wilson score interval (lo, hi) of a success rate k / n (95 % by default)."""
    if n == 0:
        return math.nan, math.nan
    p = k / n
    d = 1 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return max(0.0, c - h), min(1.0, c + h)


def _mean(v: list[float]) -> str:
    v = [x for x in v if not math.isnan(x)]
    return f"{np.mean(v):.3f} rad/s" if v else "-"


def _groups(
    results: Sequence[TrialResult], conditions: Sequence[str], schemes: Sequence[str]
) -> list[tuple[str, str, list[TrialResult]]]:
    """(condition, scheme, its trials) for every condition and scheme, in that order."""
    return [
        (c, s, [r for r in results if r.condition == c and r.scheme == s])
        for c in conditions
        for s in schemes
    ]


def summary_table(
    results: Sequence[TrialResult],
    conditions: Sequence[str],
    schemes: Sequence[str] = ("icat",),
) -> str:
    """Markdown table per condition and scheme: success, times, errors, steps, failures.

    Columns: success rate with its 95 % interval, grasp time, ee error at closure, reference
    jitter, the largest arm-reference step at action changes, the time at a joint limit.
    """
    head = (
        "| condition | scheme | trials | success | rate [95 % CI] | paper | grasp time (median) | "
        "ee error, approach end (median) | detections | qdot_ref jitter | feedback jitter | "
        "qdot_ref step at action changes (median, max) | at a joint limit | failures |\n"
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n"
    )
    rows = []
    for name, scheme, rs in _groups(results, conditions, schemes):
        n, k = len(rs), sum(r.success for r in rs)
        lo, hi = wilson(k, n)
        t = [r.t_grasped_s for r in rs if r.success]
        e = [r.ee_error_m for r in rs if not math.isnan(r.t_detected_s)]
        fails = Counter(r.reason for r in rs if not r.success)
        paper = PAPER_RATES.get(name)
        steps = [r.transition_step for r in rs if not math.isnan(r.transition_step)]
        limit = [r.joint_limit_s for r in rs]
        rows.append(
            f"| {name} | {scheme} | {n} | {k} | {k / max(n, 1):.0%} [{lo:.0%}, {hi:.0%}] | "
            f"{'-' if paper is None else f'{paper:.1%}'} | "
            f"{f'{np.median(t):.1f} s' if t else '-'} | "
            f"{f'{np.median(e) * 100:.1f} cm' if e else '-'} | "
            f"{np.mean([r.detection_rate for r in rs]) if rs else 0.0:.0%} | "
            f"{_mean([r.qdot_ref_jitter for r in rs])} | "
            f"{_mean([r.nu_feedback_jitter for r in rs])} | "
            + (f"{np.median(steps):.3f}, {max(steps):.3f} rad/s | " if steps else "- | ")
            + f"{sum(x > 0 for x in limit)} trials, {sum(limit):.1f} s | "
            f"{', '.join(f'{r} {c}' for r, c in fails.most_common()) or '-'} |"
        )
    return head + "\n".join(rows) + "\n"


def write_csv(results: Sequence[TrialResult], path: Path) -> None:
    """One row per trial, the fields of `TrialResult`."""
    names = [f.name for f in fields(TrialResult)]
    with path.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=names)
        w.writeheader()
        for r in results:
            w.writerow(r.to_row())


def read_csv(path: str | Path) -> list[TrialResult]:
    """Trial results back from a campaign CSV (to re-tabulate or re-plot)."""
    types = {f.name: f.type for f in fields(TrialResult)}
    out = []
    with Path(path).open(newline="") as fh:
        for row in csv.DictReader(fh):
            kw: dict[str, Any] = {}
            for k, v in row.items():
                t = types[k]
                if t in ("bool", bool):
                    kw[k] = v == "True"
                elif t in ("int", int):
                    kw[k] = int(v)
                elif t in ("float", float):
                    kw[k] = float(v)
                else:
                    kw[k] = v
            out.append(TrialResult(**kw))
    return out


def plot_campaign(
    results: Sequence[TrialResult],
    conditions: Sequence[str],
    path: Path,
    title: str | None = None,
    schemes: Sequence[str] = ("icat",),
) -> None:
    """Plot success rates (95 % intervals, Table I), arm reference jitter and steps.

    Per condition and scheme; the third panel (several schemes) shows the largest step of the
    arm references at action changes. `title` (e.g. the perception and resolution) goes above
    the panels.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    groups = _groups(results, conditions, schemes)
    many = len(schemes) > 1
    labels = [
        (f"{c}\n{s}" if many and len(conditions) > 1 else s if many else c).replace("_", "\n")
        for c, s, _ in groups
    ]
    fig, axes = plt.subplots(1, 3 if many else 2, figsize=(17 if many else 12, 4.5))
    a1, a2 = axes[0], axes[1]
    x = np.arange(len(groups))
    rates: list[float] = []
    err: list[list[float]] = [[], []]
    for _, _, rs in groups:
        k, n = sum(r.success for r in rs), len(rs)
        lo, hi = wilson(k, n)
        rates.append(k / max(n, 1))
        err[0].append(rates[-1] - lo)
        err[1].append(hi - rates[-1])
    a1.bar(x, rates, yerr=err, capsize=4, color="tab:blue", label="simulation (95 % CI)")
    px = [i for i, (c, _, _) in enumerate(groups) if c in PAPER_RATES]
    a1.plot(px, [PAPER_RATES[groups[i][0]] for i in px], "r*", ms=12, label="paper Table I")
    a1.set_xticks(x, labels, fontsize=8)
    a1.set_ylim(0, 1.05)
    a1.set_ylabel("grasp success rate")
    a1.legend(loc="upper left", fontsize=8)

    def box(ax: Any, values: list[list[float]], ylabel: str, title: str) -> None:
        ax.boxplot([[v for v in d if not math.isnan(v)] or [0.0] for d in values])
        ax.set_xticks(x + 1, labels, fontsize=8)
        ax.set_ylabel(ylabel)
        ax.set_title(title)

    box(
        a2,
        [[r.qdot_ref_jitter for r in rs] for _, _, rs in groups],
        "RMS step change of qdot_ref [rad/s]",
        "arm reference jitter (approach)",
    )
    if many:
        box(
            axes[2],
            [[r.transition_step for r in rs] for _, _, rs in groups],
            "largest step of qdot_ref [rad/s]",
            "arm reference step at action changes",
        )
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _manifest_record(
    config: TrialConfig,
    conds: list[str],
    schemes: list[str],
    n: int,
    seed: int,
    workers: int | None,
    scheduler: str | None,
    wall: float | None,
) -> dict[str, Any]:
    """The campaign's record: the trials' config, conditions and seeds, the rig's hash."""
    from pipevision.provenance import calibration_record, make_record
    from pipevision.sim.render_cli import DEFAULT_CALIB

    settings = {
        "trial": config,
        "conditions": conds,
        "schemes": schemes,
        "n": n,
        "seed": seed,
        "workers": workers,
        "scheduler": scheduler,
    }
    wall_s = None if wall is None else round(wall, 1)
    return make_record(
        "sim-campaign", settings, calibration_record(DEFAULT_CALIB), [], wall_s=wall_s
    )


#: Settings that do not change a trial's result: a campaign may resume with other values.
_RUN_SETTINGS = ("workers", "scheduler")
_Key = tuple[str, str, int]  # (condition, scheme, seed) of a trial


def _key(r: TrialResult) -> _Key:
    return (r.condition, r.scheme, r.seed)


def _finished_rows(out: Path, record: dict[str, Any], resume: bool) -> dict[_Key, TrialResult]:
    """The trials already in OUT/campaign.csv that this campaign may keep (resume).

    A row cut off by an interruption (no line end) is dropped. The CSV is rewritten with the
    rows kept, so that new rows are appended to whole lines.

    Raises:
        ProvenanceError: the rows there were made with other settings (or without a manifest).
    """
    from pipevision.errors import ProvenanceError
    from pipevision.provenance import read_manifest, record_changes

    path = out / "campaign.csv"
    if not resume or not path.is_file():
        path.unlink(missing_ok=True)
        return {}
    text = path.read_text()
    if "\n" in text and not text.endswith("\n"):
        text = text[: text.rindex("\n") + 1]  # the last row was cut off
    fix = "pass --no-resume to start afresh, or another --out"
    old = read_manifest(out)
    if old is None or old.get("kind") != "sim-campaign":
        raise ProvenanceError(
            f"{path} was not written by a campaign with a manifest.json beside it: it cannot "
            f"be resumed; {fix}"
        )
    changes = record_changes(old, record, ignore_config=_RUN_SETTINGS)
    if changes:
        raise ProvenanceError(
            f"{out} holds a campaign made with other settings: {'; '.join(changes)}; rerun "
            f"with its settings to resume it, {fix}"
        )
    path.write_text(text)
    try:
        rows = read_csv(path)
    except (KeyError, TypeError, ValueError) as err:
        raise ProvenanceError(f"{path}: unreadable rows ({err!r}); {fix}") from err
    return {_key(r): r for r in rows}


def _append(path: Path, result: TrialResult) -> None:
    """Append one row to the campaign CSV (with its header when new), on disk at once."""
    import os

    names = [f.name for f in fields(TrialResult)]
    new = not path.is_file() or path.stat().st_size == 0
    with path.open("a", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=names)
        if new:
            w.writeheader()
        w.writerow(result.to_row())
        fh.flush()
        os.fsync(fh.fileno())


def _warm(conditions: Sequence[MissionCondition], config: TrialConfig) -> None:
    """Fill a worker's caches: robot model, a renderer per water, the numba kernels.

    A few steps of a trial per condition render a pair and run TPIK once (`Trial` takes the
    robot model and renderer from the per-process caches of `pipevision.mission.loop`).
    """
    from pipevision.mission.loop import Trial

    for cond in {c.water: c for c in conditions}.values():
        trial = Trial(cond, config)
        for _ in range(round(config.vision_period_s / config.arm_period_s) + 1):
            trial.step()


def _local_results(
    jobs: Sequence[tuple[MissionCondition, TrialConfig]], workers: int
) -> Generator[TrialResult, None, None]:
    """The jobs' results as they finish: in this process (1 worker) or a spawned pool."""
    if workers <= 1 or len(jobs) <= 1:
        for c, cfg in jobs:
            yield _run_one(c, cfg)
        return
    pool = ProcessPoolExecutor(min(workers, len(jobs)), mp_context=get_context("spawn"))
    try:
        futures = [pool.submit(_run_one, c, cfg) for c, cfg in jobs]
        for f in as_completed(futures):
            yield f.result()
    finally:  # an interruption: drop the trials not started, keep the rows written
        pool.shutdown(wait=True, cancel_futures=True)


def _cluster_results(
    jobs: Sequence[tuple[MissionCondition, TrialConfig]],
    scheduler: str,
    conds: Sequence[MissionCondition],
    config: TrialConfig,
) -> Generator[TrialResult, None, None]:
    """The jobs' results as they finish on the Dask cluster at `scheduler` (one task each)."""
    from pipevision.cluster import connect, run_tasks

    with connect(scheduler, _warm, (list(conds), config)) as client:
        for _, result in run_tasks(client, _run_one, jobs, name="trial"):
            yield result


def run_campaign(
    out_dir: str | Path,
    conditions: Sequence[str | MissionCondition] = tuple(CONDITIONS),
    n: int = 20,
    seed: int = 0,
    workers: int = 2,
    config: TrialConfig | None = None,
    progress: Callable[[int, int, TrialResult], None] | None = None,
    schemes: Sequence[str] | None = None,
    *,
    scheduler: str | None = None,
    resume: bool = True,
    show_progress: bool = False,
) -> CampaignOutput:
    """Run `n` trials per condition and scheme on `workers` processes; write campaign.csv/.md/.png.

    `conditions`: names of `CONDITIONS` or `MissionCondition`s (e.g. a variant started over the
    pipe). `schemes` (names of `pipevision.mission.schemes.SCHEMES`): each runs the same seeds;
    None: the scheme of `config` (icat by default).

    `scheduler` (tcp://HOST:PORT): run the trials on that Dask cluster, one task per trial
    (`pipevision.cluster`), instead of `workers` local processes. Either way each finished
    trial's row is appended to campaign.csv as it arrives; a rerun into the same folder with
    the same settings (`resume`) runs only the trials not in it (other settings:
    ProvenanceError; `resume=False` starts afresh). At the end the CSV is rewritten sorted by
    condition, scheme and seed: the same file whatever ran the trials. `show_progress`: a tqdm
    bar with the trials done, the successes and the time left.

    Also writes manifest.json (`pipevision.provenance`): the TrialConfig, conditions, schemes, n,
    seed, workers, scheduler and the hash of the rendered rig's calibration (calib/sim).
    """
    if n < 1 or workers < 1 or seed < 0:
        raise ConfigError(
            f"a campaign needs n >= 1 trials per condition, workers >= 1 and seed >= 0; "
            f"got n={n}, workers={workers}, seed={seed}"
        )
    if scheduler is not None:
        from pipevision.cluster import probe

        scheduler = probe(scheduler)  # before anything is written
    by_name = {get_condition(c).name: get_condition(c) for c in conditions}
    conds = list(by_name)
    if not conds:
        raise ConfigError("a campaign needs at least one condition")
    base = config if config is not None else TrialConfig()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    schs = [check_scheme(s) for s in (schemes if schemes is not None else (base.scheme,))]
    jobs = [
        (by_name[c], TrialConfig(**{**base.__dict__, "seed": seed + i, "scheme": s}))
        for i in range(n)
        for c in conds
        for s in schs
    ]
    run_workers = None if scheduler else workers

    def record(wall: float | None) -> dict[str, Any]:
        return _manifest_record(base, conds, schs, n, seed, run_workers, scheduler, wall)

    done = _finished_rows(out, record(None), resume)
    from pipevision.provenance import write_manifest

    write_manifest(out, record(None))  # before the first row: an interrupted run can resume
    todo = [(c, cfg) for c, cfg in jobs if (c.name, cfg.scheme, cfg.seed) not in done]
    csv_path, table_path, plot_path = (out / f"campaign.{e}" for e in ("csv", "md", "png"))
    results = list(done.values())
    t0 = time.perf_counter()
    from tqdm import tqdm

    bar = tqdm(
        total=len(jobs), initial=len(results), unit="trial", disable=not show_progress,
        desc="campaign", postfix={"successes": sum(r.success for r in results)},
    )  # fmt: skip
    gen = (
        _cluster_results(todo, scheduler, list(by_name.values()), base)
        if scheduler and todo
        else _local_results(todo, workers)
    )
    try:
        for result in gen:
            _append(csv_path, result)
            results.append(result)
            bar.set_postfix(successes=sum(r.success for r in results), refresh=False)
            bar.update(1)
            if progress:
                progress(len(results), len(jobs), result)
    finally:
        gen.close()
        bar.close()
    wall = time.perf_counter() - t0
    results.sort(key=lambda r: (conds.index(r.condition), schs.index(r.scheme), r.seed))
    tmp = csv_path.with_name(".campaign.csv.tmp")
    write_csv(results, tmp)
    tmp.replace(csv_path)
    table = summary_table(results, conds, schs)
    table_path.write_text(table)
    plot_campaign(results, conds, plot_path, schemes=schs)
    write_manifest(out, record(wall))
    return CampaignOutput(tuple(results), csv_path, table_path, plot_path, table, wall)
