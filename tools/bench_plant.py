"""Benchmark the simulated plant alone: simulated seconds per wall-clock second, one core.

Run:  .venv/bin/python tools/bench_plant.py [--seconds 60] [--rates 100 200 400]

The caller steps the plant every 10 ms (as a mission running TPIK 2 at 100 Hz would) with
time-varying vehicle and joint velocity references and a closing gripper; each row is the best
of `--repeat` runs, to be robust to other load on the machine.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import math  # noqa: E402
import time  # noqa: E402
from dataclasses import replace  # noqa: E402

import numpy as np  # noqa: E402

from pipevision.errors import ModelError  # noqa: E402
from pipevision.sim.plant.arm_plant import ArmLimits  # noqa: E402
from pipevision.sim.plant.plant import Plant, PlantConfig  # noqa: E402
from pipevision.sim.plant.sensors import SensorSuiteConfig  # noqa: E402

N_JOINTS = 7


def _limits() -> ArmLimits:
    """The robot model's limits when it loads, else generic ones (same cost either way)."""
    try:
        return ArmLimits.load()
    except ModelError:
        return ArmLimits(np.full(N_JOINTS, -2.9), np.full(N_JOINTS, 2.9), np.full(N_JOINTS, 0.5))


def _configs(base_hz: float) -> dict[str, PlantConfig]:
    full = PlantConfig(base_rate_hz=base_hz)
    gyro_hz = min(100.0, base_hz)
    sensors = replace(
        full.sensors,
        gyro=replace(full.sensors.gyro, rate_hz=gyro_hz),
        ahrs=replace(full.sensors.ahrs, rate_hz=gyro_hz),
    )
    full = replace(full, sensors=sensors)
    no_sensors = SensorSuiteConfig(
        dvl=replace(sensors.dvl, enabled=False),
        ahrs=replace(sensors.ahrs, enabled=False),
        gyro=replace(sensors.gyro, enabled=False),
        depth=replace(sensors.depth, enabled=False),
    )
    return {
        "full (sensors, nav, DCL, arm)": full,
        "no DVL": replace(full, sensors=replace(sensors, dvl=replace(sensors.dvl, enabled=False))),
        "truth feedback, no sensors": replace(full, sensors=no_sensors, dcl_feedback="truth"),
    }


def run_once(config: PlantConfig, limits: ArmLimits, sim_seconds: float) -> tuple[float, float]:
    """Wall and CPU time [s] to simulate `sim_seconds` of a scripted manoeuvre."""
    plant = Plant(config, limits)
    plant.reset((0.0, 0.0, 2.5), (0.0, 0.0, 0.0))
    plant.gripper.contact_angle_rad = 0.6
    plant.gripper.set_command(1)
    dt = 0.01
    steps = round(sim_seconds / dt)
    nu_ref = np.zeros(6)
    qdot_ref = np.zeros(limits.n)
    t0, c0 = time.perf_counter(), time.process_time()
    for i in range(steps):
        t = i * dt
        nu_ref[0] = 0.15 * math.sin(0.2 * t)
        nu_ref[1] = 0.05 * math.cos(0.3 * t)
        nu_ref[5] = 0.1 * math.sin(0.25 * t)
        qdot_ref[:] = 0.1 * math.sin(0.5 * t)
        plant.step(nu_ref, qdot_ref, dt)
    return time.perf_counter() - t0, time.process_time() - c0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=60.0, help="simulated seconds per run")
    parser.add_argument(
        "--rates",
        type=float,
        nargs="+",
        default=[100.0, 200.0, 400.0],
        help="base rates [Hz] to time",
    )
    parser.add_argument("--repeat", type=int, default=3, help="runs per row (best is kept)")
    args = parser.parse_args()
    limits = _limits()
    print(
        f"plant benchmark: {args.seconds:g} simulated s per run, best of {args.repeat}, "
        f"{limits.n} joints, caller steps every 10 ms"
    )
    header = (
        f"{'base Hz':>7} | {'configuration':<30} | {'sim s / wall s':>14} | "
        f"{'sim s / CPU s':>13} | {'us / base step':>14}"
    )
    print(header)
    print("-" * len(header))
    for base_hz in args.rates:
        for name, cfg in _configs(base_hz).items():
            runs = [run_once(cfg, limits, args.seconds) for _ in range(args.repeat)]
            wall, cpu = min(r[0] for r in runs), min(r[1] for r in runs)
            per_step = wall / (args.seconds * base_hz) * 1e6
            print(
                f"{base_hz:7.0f} | {name:<30} | {args.seconds / wall:14.1f} | "
                f"{args.seconds / cpu:13.1f} | {per_step:14.1f}"
            )


if __name__ == "__main__":
    main()
