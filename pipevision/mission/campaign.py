"""Experiment campaigns: N seeded trials per condition in worker processes, CSV, table, plot.

Trial i of every condition uses seed `seed + i`, so conditions are compared on the same pools
(start pose, pipe pose, current and noise streams) wherever their start kind allows it.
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
from pipevision.mission.conditions import CONDITIONS, get_condition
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


def _run_one(condition: str, config: TrialConfig) -> TrialResult:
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


def summary_table(results: Sequence[TrialResult], conditions: Sequence[str]) -> str:
    """Markdown table: success rate with its 95 % interval, times, errors, failure reasons."""
    head = (
        "| condition | trials | success | rate [95 % CI] | paper | grasp time (median) | "
        "ee error, approach end (median) | detections | qdot_ref jitter | feedback jitter | "
        "failures |\n"
        "|---|---|---|---|---|---|---|---|---|---|---|\n"
    )
    rows = []
    for name in conditions:
        rs = [r for r in results if r.condition == name]
        n, k = len(rs), sum(r.success for r in rs)
        lo, hi = wilson(k, n)
        t = [r.t_grasped_s for r in rs if r.success]
        e = [r.ee_error_m for r in rs if not math.isnan(r.t_detected_s)]
        fails = Counter(r.reason for r in rs if not r.success)
        paper = PAPER_RATES.get(name)
        rows.append(
            f"| {name} | {n} | {k} | {k / max(n, 1):.0%} [{lo:.0%}, {hi:.0%}] | "
            f"{'-' if paper is None else f'{paper:.1%}'} | "
            f"{f'{np.median(t):.1f} s' if t else '-'} | "
            f"{f'{np.median(e) * 100:.1f} cm' if e else '-'} | "
            f"{np.mean([r.detection_rate for r in rs]):.0%} | "
            f"{_mean([r.qdot_ref_jitter for r in rs])} | "
            f"{_mean([r.nu_feedback_jitter for r in rs])} | "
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
) -> None:
    """Success rates with 95 % intervals against Table I, and the arm reference jitter.

    `title` (e.g. the perception and resolution) goes above both panels.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a1, a2) = plt.subplots(1, 2, figsize=(12, 4.5))
    x = np.arange(len(conditions))
    rates: list[float] = []
    err: list[list[float]] = [[], []]
    for name in conditions:
        rs = [r for r in results if r.condition == name]
        k, n = sum(r.success for r in rs), len(rs)
        lo, hi = wilson(k, n)
        rates.append(k / max(n, 1))
        err[0].append(rates[-1] - lo)
        err[1].append(hi - rates[-1])
    a1.bar(x, rates, yerr=err, capsize=4, color="tab:blue", label="simulation (95 % CI)")
    px = [i for i, c in enumerate(conditions) if c in PAPER_RATES]
    a1.plot(px, [PAPER_RATES[conditions[i]] for i in px], "r*", ms=12, label="paper Table I")
    a1.set_xticks(x, [c.replace("_", "\n") for c in conditions], fontsize=8)
    a1.set_ylim(0, 1.05)
    a1.set_ylabel("grasp success rate")
    a1.legend(loc="upper left", fontsize=8)
    data = [[r.qdot_ref_jitter for r in results if r.condition == c] for c in conditions]
    a2.boxplot([[v for v in d if not math.isnan(v)] or [0.0] for d in data])
    a2.set_xticks(x + 1, [c.replace("_", "\n") for c in conditions], fontsize=8)
    a2.set_ylabel("RMS step change of qdot_ref [rad/s]")
    a2.set_title("arm reference jitter (approach)")
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def run_campaign(
    out_dir: str | Path,
    conditions: Sequence[str] = tuple(CONDITIONS),
    n: int = 20,
    seed: int = 0,
    workers: int = 2,
    config: TrialConfig | None = None,
    progress: Callable[[int, int, TrialResult], None] | None = None,
) -> CampaignOutput:
    """Run `n` trials per condition on `workers` processes; write campaign.csv/.md/.png."""
    if n < 1 or workers < 1 or seed < 0:
        raise ConfigError(
            f"a campaign needs n >= 1 trials per condition, workers >= 1 and seed >= 0; "
            f"got n={n}, workers={workers}, seed={seed}"
        )
    conds = [get_condition(c).name for c in conditions]
    if not conds:
        raise ConfigError("a campaign needs at least one condition")
    base = config if config is not None else TrialConfig()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    jobs = [
        (c, TrialConfig(**{**base.__dict__, "seed": seed + i})) for i in range(n) for c in conds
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
    results.sort(key=lambda r: (conds.index(r.condition), r.seed))
    csv_path, table_path, plot_path = (out / f"campaign.{e}" for e in ("csv", "md", "png"))
    write_csv(results, csv_path)
    table = summary_table(results, conds)
    table_path.write_text(table)
    plot_campaign(results, conds, plot_path)
    return CampaignOutput(tuple(results), csv_path, table_path, plot_path, table, wall)
