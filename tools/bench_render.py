"""Benchmark the synthetic renderer: stereo pairs per second on one core, full and binned.

    .venv/bin/python tools/bench_render.py [--n 10] [--conditions clear,night]

Open3d casts with one thread, OpenCV is limited to one thread and numba kernels are serial, so
the figures are for one core: the CPU time per pair is what one free core would take (the wall
time also counts waiting for the core when the machine is shared). Scenes are the built-in
scenario with the arm stowed (out of view) and with the arm occluding the pipe (the grasp
posture, the pipe under the gripper).
"""

from __future__ import annotations

import argparse
import time

import cv2
import numpy as np

from pipevision.calib_files import load_stereo
from pipevision.sim.render.files import DEFAULT_CALIB
from pipevision.sim.render.renderer import Renderer
from pipevision.sim.render.scenario import ScenarioConfig, random_scene


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=10, help="pairs timed per row")
    parser.add_argument("--conditions", default="clear,night,slightly_turbid,very_turbid")
    args = parser.parse_args()
    cv2.setNumThreads(1)
    rig = load_stereo(DEFAULT_CALIB)
    scenes = {
        "arm stowed": ScenarioConfig(arm="stowed"),
        "arm occluding": ScenarioConfig(arm="reach", under_gripper=True),
    }
    print(
        f"{'condition':16s} {'scene':14s} {'binning':>7s} {'wall ms':>8s} {'cpu ms':>8s} "
        f"{'pairs/s':>8s} (per CPU s)"
    )
    for condition in args.conditions.split(","):
        for binning, scale in ((1, 1.0), (2, 1.0)):
            renderer = Renderer(rig.scaled(scale), condition, binning=binning)
            for name, cfg in scenes.items():
                rng = np.random.default_rng(0)
                batch = [
                    random_scene(rng, renderer.robot.T_vehicle_cam, cfg=cfg) for _ in range(args.n)
                ]
                renderer.render(batch[0], 0)  # warm-up: numba kernels, ray caches
                wall, cpu = [], []
                for i, scene in enumerate(batch):
                    t0, c0 = time.perf_counter(), time.process_time()
                    renderer.render(scene, i)
                    wall.append(time.perf_counter() - t0)
                    cpu.append(time.process_time() - c0)
                ms, cpu_ms = 1000 * float(np.median(wall)), 1000 * float(np.median(cpu))
                print(
                    f"{condition:16s} {name:14s} {binning:7d} {ms:8.1f} {cpu_ms:8.1f} "
                    f"{1000 / cpu_ms:8.2f}"
                )


if __name__ == "__main__":
    main()
