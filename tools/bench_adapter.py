"""Latency of the three-process chain against the in-process loop, both timed in this run.

Three processes (`pipevision sim plant`, `stream sim:EP`, `control`) on loopback: per pose, the
wall time from the pair rendered -> pose published (vision) -> reference published
(controller) -> reference applied (plant), median and p95 (the plant's `latency` summary).
In-process reference, the same chain without transport: `Trial.step` on the steps that render a
pair, timed around its parts: the pipeline (render -> pose), then the target, TPIK 1/2 and the
plant step (pose -> applied); render -> applied is the step without the rendering itself.

The processes' links include waiting: the controller steps on each new robot state and the
plant applies references at its next step, one arm period (0.02 s of plant time) apart, i.e.
0.02 / rate s of wall time; at --rate 0.25 a link waits up to 80 ms.

    PYTHONPATH=. .venv/bin/python tools/bench_adapter.py [--scale 0.125] [--seconds 40]
        [--rate 0.25]
"""

from __future__ import annotations

import argparse
import time
from typing import Any

import numpy as np

from pipevision.mission.conditions import DEFAULT_CONDITION
from pipevision.mission.loop import Trial
from pipevision.mission.plant_process import LINKS
from pipevision.mission.trial import TrialConfig
from pipevision.runs.processes import start_parts, stop_parts


def in_process(scale: float, sim_s: float) -> dict[str, list[float]]:
    """The in-process loop's links [s] (median, p95, n) over `sim_s` of plant time."""
    trial = Trial(DEFAULT_CONDITION, TrialConfig(image_scale=scale, perception="pipeline"))
    marks: dict[str, float] = {}

    def timed(name: str, fn: Any) -> Any:
        def wrapper(*args: Any, **kwargs: Any) -> Any:
            out = fn(*args, **kwargs)
            marks[name] = time.perf_counter()
            return out

        return wrapper

    trial.renderer.render = timed("rendered", trial.renderer.render)  # type: ignore[method-assign]
    trial.perception.measure = timed("pose", trial.perception.measure)  # type: ignore[method-assign]
    rows = []
    while trial.k * trial.config.arm_period_s < sim_s:
        marks.clear()
        trial.step()
        end = time.perf_counter()
        if "pose" in marks:
            r, p = marks["rendered"], marks["pose"]
            rows.append((p - r, end - p, end - r))
    a = np.asarray(rows)
    cols = {LINKS[0]: a[:, 0], "pose_to_applied": a[:, 1], LINKS[3]: a[:, 2]}
    return {k: [float(np.median(v)), float(np.percentile(v, 95)), len(v)] for k, v in cols.items()}


def processes(scale: float, seconds: float, rate: float) -> dict[str, list[float]]:
    """The plant's latency table after `seconds` of the three-process demo."""
    procs, lines, readers = start_parts(0, scale, DEFAULT_CONDITION, rate)
    try:
        time.sleep(seconds)
    finally:
        stop_parts(procs, readers)
    summary = next(d["summary"] for d in lines["plant"] if "summary" in d)
    return summary["latency"]


def main() -> None:
    """Print the table."""
    ap = argparse.ArgumentParser()
    ap.add_argument("--scale", type=float, default=0.125)
    ap.add_argument("--seconds", type=float, default=40.0, help="wall time of the process run")
    ap.add_argument("--rate", type=float, default=0.25, help="plant seconds per wall second")
    ap.add_argument("--sim", type=float, default=8.0, help="in-process: plant seconds")
    a = ap.parse_args()
    lat = processes(a.scale, a.seconds, a.rate)
    ref = in_process(a.scale, a.sim)
    base = ref[LINKS[3]][0]
    print(
        f"image scale {a.scale}, plant rate {a.rate} (a state every {20 / a.rate:.0f} ms wall); "
        "ratio: median / the in-process render -> applied"
    )
    print("| chain | link | median ms | p95 ms | n | ratio |\n|---|---|---|---|---|---|")
    for chain, table in (("three processes", lat), ("in-process loop", ref)):
        for name, (med, p95, n) in table.items():
            link = name.replace("_to_", " -> ")
            print(
                f"| {chain} | {link} | {med * 1e3:.1f} | {p95 * 1e3:.1f} | {int(n)} | "
                f"{med / base:.2f} |"
            )


if __name__ == "__main__":
    main()
