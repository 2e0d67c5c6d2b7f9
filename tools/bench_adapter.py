"""Latency of the three-process chain against the in-process loop, both timed in this run.

Three processes (plant + renderer, vision stream, controller) on loopback: per pose, the wall
time from the pair rendered -> pose published (vision) -> reference published (controller) ->
reference applied (plant), median and p95. In-process reference: `Trial.step` on the steps that
render a pair (render, pipeline, target, TPIK 1/2, plant step: the same chain without transport).

    PYTHONPATH=. .venv/bin/python tools/bench_adapter.py [--scale 0.125] [--seconds 40]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from pipevision.mission.conditions import DEFAULT_CONDITION
from pipevision.mission.loop import Trial
from pipevision.mission.processes import start_parts, stop_pid
from pipevision.mission.trial import TrialConfig


def in_process(scale: float, sim_s: float) -> np.ndarray:
    """Wall time [s] of the loop's vision steps (render -> pipeline -> control -> plant)."""
    trial = Trial(DEFAULT_CONDITION, TrialConfig(image_scale=scale, perception="pipeline"))
    every = round(trial.config.vision_period_s / trial.config.arm_period_s)
    out = []
    while trial.k * trial.config.arm_period_s < sim_s:
        vision = trial.k % every == 0
        t0 = time.perf_counter()
        trial.step()
        if vision:
            out.append(time.perf_counter() - t0)
    return np.asarray(out)


def processes(scale: float, seconds: float, rate: float) -> dict:
    """The plant's latency table after `seconds` of the three-process demo."""
    procs, lines, readers = start_parts(0, scale, DEFAULT_CONDITION, rate)
    try:
        time.sleep(seconds)
    finally:
        for name in ("control", "vision", "plant"):
            stop_pid(procs[name])
        for th in readers:
            th.join(2.0)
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
    ref_med, ref_p95 = float(np.median(ref)), float(np.percentile(ref, 95))
    print(f"image scale {a.scale}, plant rate {a.rate}; ratio: median against the in-process step")
    print(f"{'link':28s} {'median ms':>10s} {'p95 ms':>8s} {'n':>5s} {'ratio':>6s}")
    for name, (med, p95, n) in lat.items():
        print(f"{name:28s} {med * 1e3:10.1f} {p95 * 1e3:8.1f} {n:5d} {med / ref_med:6.2f}")
    print(
        f"{'in-process vision step':28s} {ref_med * 1e3:10.1f} {ref_p95 * 1e3:8.1f} "
        f"{ref.size:5d} {1.0:6.2f}"
    )


if __name__ == "__main__":
    main()
