"""Benchmark the vision pipeline's throughput: time per stage per stereo pair, on one core.

    .venv/bin/python tools/bench_pipeline.py [--n 20] [--condition clear]

Pairs are rendered first (not timed), then each is run through `Pipeline.process` twice and the
second run timed, with OpenCV limited to one thread. Rows: full resolution (1292x964) and 2x2
binned (646x482, the pipeline built on the binned calibration), arm stowed and arm occluding,
each with the arm still and moving: "moving" runs the untimed call with every joint 0.003 rad
back (the frame before, as in every grasp), so the timed call recomputes the arm mask (with
the arm still it is kept: `arm_mask` 0.0). Stage columns are wall-clock medians; `cpu` is the
median process CPU time of the whole `Pipeline.process` call (`time.process_time`), which a
busy shared machine inflates less.
`--repeats R` times each pair R times (the medians are over all of them).
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from collections import defaultdict

import cv2
import numpy as np

from pipevision.calib_files import load_stereo
from pipevision.sim.render.files import DEFAULT_CALIB
from pipevision.sim.render.renderer import Renderer
from pipevision.sim.render.scenario import ScenarioConfig, random_scene
from pipevision.vision.frame import StereoFrame
from pipevision.vision.pipeline import Pipeline

ARM_STEP_RAD = 0.003  # the moving arm: every joint turns by this per frame
STAGES = ("arm_mask", "resize", "grey", "roi", "edges", "axis", "end_frames", "total")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=20, help="pairs per row")
    parser.add_argument("--condition", default="clear")
    parser.add_argument("--repeats", type=int, default=1, help="timed runs per pair")
    args = parser.parse_args()
    cv2.setNumThreads(1)
    rig = load_stereo(DEFAULT_CALIB)
    print(f"median per stereo pair [ms], {args.n} pairs, condition {args.condition}, one core")
    cols = " ".join(f"{s:>10s}" for s in (*STAGES, "cpu"))
    print(f"{'resolution':10s} {'scene, arm':22s} {cols}   Hz")
    for binning in (1, 2):
        renderer = Renderer(rig, args.condition, binning=binning)
        pipeline = Pipeline(renderer.out_rig, robot=renderer.robot)
        for name, cfg in (
            ("arm stowed", ScenarioConfig(arm="stowed")),
            ("arm occluding", ScenarioConfig(arm="reach", under_gripper=True)),
        ):
            rng = np.random.default_rng(7)
            frames = []
            for i in range(args.n):
                scene = random_scene(rng, renderer.robot.T_vehicle_cam, cfg=cfg)
                pair = renderer.render(scene, i)
                frames.append(StereoFrame(pair.left, pair.right, i, q_arm=scene.q_arm))
            size = f"{renderer.out_rig.left.width}x{renderer.out_rig.left.height}"
            for arm in ("still", "moving"):
                row(pipeline, frames, f"{name}, {arm}", size, arm == "moving", args.repeats)


def row(
    pipeline: Pipeline, frames: list[StereoFrame], name: str, size: str, moving: bool, repeats: int
) -> None:
    """One row: the medians over the pairs, the arm still or moving."""
    times = defaultdict(list)
    back = ARM_STEP_RAD if moving else 0.0
    for frame in frames:
        assert frame.q_arm is not None
        before = dataclasses.replace(frame, q_arm=frame.q_arm - back)
        pipeline.process(before)
        for _ in range(repeats):
            if back:
                pipeline.process(before)  # the arm as it was a frame before
            c0 = time.process_time()
            t = pipeline.process(frame).times_ms
            times["cpu"].append((time.process_time() - c0) * 1e3)
            for stage in STAGES:
                # Per-image stages are summed over both cameras.
                times[stage].append(
                    t.get(stage, 0.0) + t.get(f"left_{stage}", 0.0) + t.get(f"right_{stage}", 0.0)
                )
    med = {s: float(np.median(v)) for s, v in times.items()}
    cells = " ".join(f"{med[s]:10.1f}" for s in STAGES)
    print(f"{size:10s} {name:22s} {cells} {med['cpu']:10.1f} {1000 / med['total']:5.1f}")


if __name__ == "__main__":
    main()
