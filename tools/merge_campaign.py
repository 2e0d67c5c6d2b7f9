"""Merge campaign chunks (separate `sim campaign --seed S --n K --out DIR` runs) into one.

A long campaign run in chunks of seeds survives a stop: every finished chunk has its
campaign.csv. This reads the chunks' CSVs (`pipevision.runs.campaign.read_csv`), keeps one
row per (condition, scheme, seed) and, with `--common-seeds`, only the seeds every scheme of a
condition has, so that schemes are compared on the same trials. It writes OUT/campaign.csv,
OUT/campaign.md (`summary_table`, plus the success among the trials that detected the pipe)
and OUT/campaign.png (`plot_campaign`), and prints the table.

Usage: .venv/bin/python tools/merge_campaign.py OUT CHUNK_DIR [CHUNK_DIR ...]
           [--common-seeds] [--title TEXT]
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
from pathlib import Path

from pipevision.mission.trial import TrialResult
from pipevision.runs.campaign_table import plot_campaign, read_csv, summary_table, write_csv


def merge(chunks: list[Path], common_seeds: bool) -> list[TrialResult]:
    """The chunks' trials, one per (condition, scheme, seed), optionally on common seeds."""
    rows: dict[tuple[str, str, int], TrialResult] = {}
    for d in chunks:
        csv_path = d / "campaign.csv" if d.is_dir() else d
        if csv_path.suffix != ".csv" or not csv_path.exists():
            print(f"skipped {d}: no campaign.csv (chunk not finished)", file=sys.stderr)
            continue
        for r in read_csv(csv_path):
            rows[(r.condition, r.scheme, r.seed)] = r
    results = list(rows.values())
    if common_seeds:
        keep = []
        for c in dict.fromkeys(r.condition for r in results):
            rs = [r for r in results if r.condition == c]
            schemes = set(r.scheme for r in rs)
            seeds = set.intersection(*({r.seed for r in rs if r.scheme == s} for s in schemes))
            keep += [r for r in rs if r.seed in seeds]
        results = keep
    order = {c: i for i, c in enumerate(dict.fromkeys(r.condition for r in results))}
    return sorted(results, key=lambda r: (order[r.condition], r.scheme, r.seed))


def detected_table(results: list[TrialResult], conds: list[str], schemes: list[str]) -> str:
    """Success among the trials that detected the pipe (the schemes differ after detection)."""
    lines = [
        "| condition | scheme | detected | grasped | rate | detection to grasp (median) |",
        "|---|---|---|---|---|---|",
    ]
    for c in conds:
        for s in schemes:
            rs = [r for r in results if r.condition == c and r.scheme == s]
            det = [r for r in rs if not math.isnan(r.t_detected_s)]
            k = sum(r.success for r in det)
            rate = f"{k / len(det):.0%}" if det else "-"
            dt = [r.t_grasped_s - r.t_detected_s for r in det if r.success]
            med = f"{statistics.median(dt):.1f} s" if dt else "-"
            lines.append(f"| {c} | {s} | {len(det)} of {len(rs)} | {k} | {rate} | {med} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    """Merge, write, print."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("out", type=Path)
    p.add_argument("chunks", type=Path, nargs="+")
    p.add_argument("--common-seeds", action="store_true")
    p.add_argument("--title", default=None)
    a = p.parse_args(argv)
    results = merge(a.chunks, a.common_seeds)
    if not results:
        print("no finished chunk", file=sys.stderr)
        return 1
    conds = list(dict.fromkeys(r.condition for r in results))
    order = ("icat", "sequential", "no_activations", "single_tpik")
    found = set(r.scheme for r in results)
    schemes = [s for s in order if s in found] + sorted(found - set(order))
    a.out.mkdir(parents=True, exist_ok=True)
    write_csv(results, a.out / "campaign.csv")
    table = summary_table(results, conds, schemes)
    det = detected_table(results, conds, schemes)
    (a.out / "campaign.md").write_text(table + "\n" + det)
    plot_campaign(results, conds, a.out / "campaign.png", title=a.title, schemes=schemes)
    for c in conds:
        for s in schemes:
            seeds = sorted(r.seed for r in results if r.condition == c and r.scheme == s)
            print(f"{c} {s}: {len(seeds)} trials, seeds {seeds[0]}-{seeds[-1]}")
    print(table)
    print(det)
    return 0


if __name__ == "__main__":
    sys.exit(main())
