"""A campaign's results as files and figures.

The CSV of trial rows, the summary table (success with its Wilson interval per condition and
scheme, beside the paper's Table I) and the plot.
"""

from __future__ import annotations

import csv
import math
from collections import Counter
from collections.abc import Sequence
from dataclasses import fields
from pathlib import Path
from typing import Any

import numpy as np

from pipevision.mission.trial import TrialResult

#: The paper's Table I success rates for the conditions that mirror its campaigns.
PAPER_RATES = {
    "bad_visibility_manual": 4 / 16,
    "no_dvl_no_compensation": 4 / 13,
    "dvl_filtered_compensation": 12 / 17,
}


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
