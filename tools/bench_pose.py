"""Benchmark the 3D pipe pose against the renderer's truth, per condition.

    .venv/bin/python tools/bench_pose.py [--n 200] [--conditions clear,night,...] [--workers 2]

Each row: N seeded scenes at 1 to 2.5 m from the left camera, rendered at full resolution
(1292x964) and run through `Pipeline` (no tracking: every pair on its own). "occluded" is clear
water with the pipe under the gripper of the arm in its grasp posture. Errors: the angle between
the fitted and the true axis; the distance of the true pipe centre from the fitted axis line;
the end point (when one is reported) from the nearer true end cap centre.
"""

from __future__ import annotations

import argparse
import time
from concurrent.futures import ProcessPoolExecutor
from typing import Any

import numpy as np
from tqdm import tqdm

ROWS = {
    "clear": ("clear", {}),
    "night": ("night", {}),
    "slightly_turbid": ("slightly_turbid", {}),
    "very_turbid": ("very_turbid", {}),
    "occluded": ("clear", {"arm": "reach", "under_gripper": True}),
}
_STATE: dict[str, Any] = {}


def _init() -> None:
    import cv2

    from pipevision.calib_files import load_stereo
    from pipevision.sim.render.files import DEFAULT_CALIB
    from pipevision.vision.pipeline import Pipeline

    cv2.setNumThreads(1)
    rig = load_stereo(DEFAULT_CALIB)
    _STATE["rig"] = rig
    _STATE["pipeline"] = Pipeline(rig)
    _STATE["renderers"] = {}


def _trial(args: tuple[str, int]) -> dict[str, Any]:
    from pipevision.sim.render.renderer import Renderer
    from pipevision.sim.render.scenario import ScenarioConfig, random_scene
    from pipevision.vision.frame import StereoFrame

    row, seed = args
    condition, overrides = ROWS[row]
    renderers = _STATE["renderers"]
    if condition not in renderers:
        renderers[condition] = Renderer(_STATE["rig"], condition)
    r = renderers[condition]
    cfg = ScenarioConfig(range_m=(1.0, 2.5), **overrides)
    scene = random_scene(np.random.default_rng(seed), r.robot.T_vehicle_cam, cfg=cfg)
    pair = r.render(scene, seed)
    truth = pair.truth.pipes[0]
    frame = StereoFrame(
        pair.left, pair.right, seed, q_arm=scene.q_arm, gravity_cam=pair.truth.gravity_cam
    )
    det = _STATE["pipeline"].process(frame)
    out: dict[str, Any] = {"detected": det.detected, "ms": det.times_ms["total"]}
    if det.axis is not None:
        u, p, c = det.axis.direction, det.axis.point, truth.axis_point
        out["angle_deg"] = float(np.degrees(np.arccos(min(1.0, abs(u @ truth.axis_dir)))))
        w = c - p
        out["dist_cm"] = 100 * float(np.linalg.norm(w - (w @ u) * u))
    if det.end is not None:
        out["end_cm"] = 100 * float(
            min(np.linalg.norm(det.end.point - e) for e in truth.end_points)
        )
    return out


def _stat(values: list[float], q: float) -> str:
    return f"{np.percentile(values, q):7.3f}" if values else "      -"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=200, help="scenes per condition")
    parser.add_argument("--conditions", default="clear,night,slightly_turbid,occluded")
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    rows = args.conditions.split(",")
    unknown = set(rows) - set(ROWS)
    if unknown:
        parser.error(f"unknown conditions {sorted(unknown)}; expected some of {sorted(ROWS)}")
    jobs = [(row, 1000 * k + i) for k, row in enumerate(rows) for i in range(args.n)]
    t0 = time.perf_counter()
    with ProcessPoolExecutor(args.workers, initializer=_init) as pool:
        results = list(tqdm(pool.map(_trial, jobs, chunksize=4), total=len(jobs), unit="pair"))
    print(f"\n{args.n} scenes per condition, 1-2.5 m, 1292x964, {time.perf_counter() - t0:.0f} s")
    head = (
        "condition        detect  angle med  angle p95  dist med  dist p95  end med  end p95  ends"
    )
    print(head + "\n" + "-" * len(head))
    for k, row in enumerate(rows):
        res = results[k * args.n : (k + 1) * args.n]
        a = [r["angle_deg"] for r in res if "angle_deg" in r]
        d = [r["dist_cm"] for r in res if "dist_cm" in r]
        e = [r["end_cm"] for r in res if "end_cm" in r]
        rate = 100 * np.mean([r["detected"] for r in res])
        print(
            f"{row:16s} {rate:5.1f}%    {_stat(a, 50)}    {_stat(a, 95)}   {_stat(d, 50)}   "
            f"{_stat(d, 95)}  {_stat(e, 50)}  {_stat(e, 95)}  {len(e):4d}"
        )
    print("angle [deg], distance of the true centre from the fitted axis [cm], end point [cm]")


if __name__ == "__main__":
    main()
