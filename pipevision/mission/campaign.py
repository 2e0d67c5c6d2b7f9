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
from collections.abc import Callable, Sequence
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


def _write_manifest(
    out: Path,
    config: TrialConfig,
    conds: list[str],
    schemes: list[str],
    n: int,
    seed: int,
    workers: int,
    wall: float,
) -> None:
    """OUT/manifest.json: the trials' config, conditions and seeds, the rendered rig's hash."""
    from pipevision.provenance import calibration_record, make_record, write_manifest
    from pipevision.sim.render_cli import DEFAULT_CALIB

    settings = {
        "trial": config,
        "conditions": conds,
        "schemes": schemes,
        "n": n,
        "seed": seed,
        "workers": workers,
    }
    record = make_record(
        "sim-campaign", settings, calibration_record(DEFAULT_CALIB), [], wall_s=round(wall, 1)
    )
    write_manifest(out, record)


def run_campaign(
    out_dir: str | Path,
    conditions: Sequence[str | MissionCondition] = tuple(CONDITIONS),
    n: int = 20,
    seed: int = 0,
    workers: int = 2,
    config: TrialConfig | None = None,
    progress: Callable[[int, int, TrialResult], None] | None = None,
    schemes: Sequence[str] | None = None,
) -> CampaignOutput:
    """Run `n` trials per condition and scheme on `workers` processes; write campaign.csv/.md/.png.

    `conditions`: names of `CONDITIONS` or `MissionCondition`s (e.g. a variant started over the
    pipe). `schemes` (names of `pipevision.mission.schemes.SCHEMES`): each runs the same seeds;
    None: the scheme of `config` (icat by default).

    Also writes manifest.json (`pipevision.provenance`): the TrialConfig, conditions, schemes, n,
    seed, workers and the hash of the rendered rig's calibration (calib/sim).
    """
    if n < 1 or workers < 1 or seed < 0:
        raise ConfigError(
            f"a campaign needs n >= 1 trials per condition, workers >= 1 and seed >= 0; "
            f"got n={n}, workers={workers}, seed={seed}"
        )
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
    results: list[TrialResult] = []
    t0 = time.perf_counter()
    if workers <= 1:
        for c, cfg in jobs:
            results.append(_run_one(c, cfg))
            if progress:
                progress(len(results), len(jobs), results[-1])
    else:
        with ProcessPoolExecutor(workers, mp_context=get_context("spawn")) as pool:
            futures = [pool.submit(_run_one, c, cfg) for c, cfg in jobs]
            for f in as_completed(futures):
                results.append(f.result())
                if progress:
                    progress(len(results), len(jobs), results[-1])
    wall = time.perf_counter() - t0
    results.sort(key=lambda r: (conds.index(r.condition), schs.index(r.scheme), r.seed))
    csv_path, table_path, plot_path = (out / f"campaign.{e}" for e in ("csv", "md", "png"))
    write_csv(results, csv_path)
    table = summary_table(results, conds, schs)
    table_path.write_text(table)
    plot_campaign(results, conds, plot_path, schemes=schs)
    _write_manifest(out, base, conds, schs, n, seed, workers, wall)
    return CampaignOutput(tuple(results), csv_path, table_path, plot_path, table, wall)
