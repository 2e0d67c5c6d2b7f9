"""Benchmark the synthetic renderer: stereo pairs per second on one core, full and binned.

    .venv/bin/python tools/bench_render.py [--n 10] [--conditions clear,night]

Open3d casts with one thread, OpenCV is limited to one thread and numba kernels are serial, so
the figures are for one core. Scenes are the built-in scenario with the arm stowed (out of view)
and with the arm occluding the pipe (the grasp posture, the pipe under the gripper).
"""

from __future__ import annotations

import argparse
import time

import cv2
import numpy as np

from pipevision.calib_files import load_stereo
from pipevision.sim.render import Renderer
from pipevision.sim.render_cli import DEFAULT_CALIB
from pipevision.sim.scenario import ScenarioConfig, random_scene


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
    print(f"{'condition':16s} {'scene':14s} {'binning':>7s} {'ms/pair':>8s} {'pairs/s':>8s}")
    for condition in args.conditions.split(","):
        for binning, scale in ((1, 1.0), (2, 1.0)):
            renderer = Renderer(rig.scaled(scale), condition, binning=binning)
            for name, cfg in scenes.items():
                rng = np.random.default_rng(0)
                batch = [
                    random_scene(rng, renderer.robot.T_vehicle_cam, cfg=cfg) for _ in range(args.n)
                ]
                renderer.render(batch[0], 0)  # warm-up: numba kernels, ray caches
                times = []
                for i, scene in enumerate(batch):
                    t0 = time.perf_counter()
                    renderer.render(scene, i)
                    times.append(time.perf_counter() - t0)
                ms = 1000 * float(np.median(times))
                print(f"{condition:16s} {name:14s} {binning:7d} {ms:8.1f} {1000 / ms:8.2f}")


if __name__ == "__main__":
    main()
