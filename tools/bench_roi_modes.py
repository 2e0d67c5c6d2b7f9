"""The ROI modes (issue 25) on rendered pipes of eight colours: found rate per colour and floor.

Renders calib/sim scaled by --scale (default 0.5, 646x482), clear water, `make_scene` seeds
--seed0 .. --seed0 + n - 1 with the arm stowed, one scene per seed for every colour and floor,
and counts the pairs whose axis is within 1 deg and 2 cm of the renderer's truth, per ROI
mode; then the per-pair time of each mode on the same frames, interleaved, as a ratio to the
colour path on the yellow pipe. Prints markdown tables (docs/detection.md, "ROI modes").

    .venv/bin/python tools/bench_roi_modes.py --n 10
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests"))

from conftest import make_scene  # noqa: E402
from test_any_pipe import COLOURS, coloured, found  # noqa: E402

from pipevision.calib_files import load_stereo  # noqa: E402
from pipevision.robot import RobotModel  # noqa: E402
from pipevision.sim.render.renderer import Renderer  # noqa: E402
from pipevision.vision.frame import StereoFrame  # noqa: E402
from pipevision.vision.image.detect2d import Detect2DConfig  # noqa: E402
from pipevision.vision.image.roi import RoiConfig  # noqa: E402
from pipevision.vision.pipeline import Pipeline, PipelineConfig  # noqa: E402

FLOORS = ("tiles", "sand")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=10, help="scenes per colour and floor")
    ap.add_argument("--seed0", type=int, default=500)
    ap.add_argument("--scale", type=float, default=0.5, help="of calib/sim's 1292x964")
    ap.add_argument("--modes", default="colour,auto", help="ROI modes to count")
    ap.add_argument("--timing", type=int, default=3, help="timed repeats (0: none)")
    a = ap.parse_args()
    rig = load_stereo(REPO / "calib" / "sim")
    rig = rig if a.scale == 1 else rig.scaled(a.scale)
    robot = RobotModel.load()
    renderer = Renderer(rig, "clear", robot=robot)
    data = []
    for floor in FLOORS:
        for seed in range(a.seed0, a.seed0 + a.n):
            scene = make_scene(robot, seed, arm="stowed", floor_kind=floor)
            for name, rgb in COLOURS.items():
                pair = renderer.render(coloured(scene, rgb), seed)
                frame = StereoFrame(pair.left, pair.right, seed, q_arm=scene.q_arm)
                data.append((floor, name, frame, pair.truth.pipes[0]))

    def pipeline(mode: str) -> Pipeline:
        d2 = Detect2DConfig(roi=RoiConfig(mode=mode))
        return Pipeline(rig, PipelineConfig(detect2d=d2), robot=robot)

    modes = a.modes.split(",")
    print("| floor | colour | " + " | ".join(f"{m}" for m in modes) + " |")
    print("|---|---|" + "---|" * len(modes))
    counts = {m: {} for m in modes}
    for m in modes:
        p = pipeline(m)
        for floor, name, frame, truth in data:
            hit = found(p.process(frame), truth)
            counts[m].setdefault((floor, name), []).append(hit)
    for floor in FLOORS:
        for name in COLOURS:
            cells = [f"{sum(counts[m][(floor, name)])}/{a.n}" for m in modes]
            print(f"| {floor} | {name} | " + " | ".join(cells) + " |")
    if a.timing <= 0:
        return
    ps = {m: pipeline(m) for m in ("colour", "auto", "shape")}
    times: dict[tuple[str, str], list[float]] = {}
    for _ in range(a.timing):
        for floor, name, frame, _ in data:
            if floor != "tiles" or name not in ("yellow", "grey", "green"):
                continue
            for m, p in ps.items():
                t0 = time.perf_counter()
                p.process(frame)
                times.setdefault((name, m), []).append((time.perf_counter() - t0) * 1e3)
    base = float(np.median(times[("yellow", "colour")]))
    print("\n| pipe | mode | median per pair [ms] | ratio to the colour path (yellow) |")
    print("|---|---|---|---|")
    for (name, m), v in times.items():
        print(f"| {name} | {m} | {np.median(v):.1f} | {np.median(v) / base:.2f} |")


if __name__ == "__main__":
    main()
