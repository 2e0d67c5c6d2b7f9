"""Benchmark of the 2D pipe detection against the renderer's ground truth.

For each condition: N rendered stereo pairs with a pipe on a tiled pool floor (3 in 4 with the
arm stowed out of view, 1 in 4 with the pipe under the gripper, the arm occluding it) and
N_EMPTY pairs without a pipe (the same scenes, pipe removed). Per image, the detected limbs
are compared with the true limbs
(`pipevision.vision.pose.true_lines.true_limb_lines`) in the undistorted frame:
angle error [deg] and the distance of the detected segment's midpoint from the true line [px].
A terminal counts as detected when a detected terminal's point on the true axis image is
within 3 px of the true terminal point, for each end that is in view (inside the image, in
front, no arm within 20 px of it).

Usage:
    .venv/bin/python tools/bench_detect.py --n 200 --conditions clear night slightly_turbid
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from pipevision.calib_files import load_stereo  # noqa: E402
from pipevision.robot import RobotModel  # noqa: E402
from pipevision.sim.render.renderer import Renderer  # noqa: E402
from pipevision.sim.render.scenario import ScenarioConfig, random_scene  # noqa: E402
from pipevision.transforms import invert_T  # noqa: E402
from pipevision.vision.edges.types import terminal_point  # noqa: E402
from pipevision.vision.image.detect2d import StereoDetector2D  # noqa: E402
from pipevision.vision.pose.true_lines import (  # noqa: E402
    axis_in_camera,
    line_errors,
    true_axis_line,
    true_limb_lines,
    true_terminal_line,
)

CALIB = Path(__file__).resolve().parents[1] / "calib" / "sim"
TERMINAL_TOL_PX = 3.0
_STATE: dict = {}


def _init(condition: str) -> None:
    rig = load_stereo(CALIB)
    robot = RobotModel.load()
    _STATE.update(
        renderer=Renderer(rig, condition, robot=robot),
        detector=StereoDetector2D(rig, robot),
        robot=robot,
        rig=rig,
    )
    # warm the caches (undistortion tables, pixel rays) so that stage times are steady-state
    blank = np.zeros((rig.left.height, rig.left.width, 3), np.uint8)
    _STATE["detector"].detect(blank, blank)


def _scene(seed: int, empty: bool):
    robot = _STATE["robot"]
    occluded = seed % 4 == 3
    cfg = ScenarioConfig(arm="reach", under_gripper=True) if occluded else ScenarioConfig()
    scene = random_scene(np.random.default_rng(seed), robot.T_vehicle_cam, cfg=cfg)
    if empty:
        scene = dataclasses.replace(scene, pipes=())
    return scene, occluded


def _end_visible(cam, labels, e_cam: np.ndarray) -> bool:
    if e_cam[2] <= 0.2:
        return False
    uv = cam.project(e_cam[None])[0]
    m = 20
    if not (m <= uv[0] < cam.width - m and m <= uv[1] < cam.height - m):
        return False
    u, v = int(round(uv[0])), int(round(uv[1]))
    patch = labels[v - m : v + m + 1, u - m : u + m + 1]
    return not np.any((patch == 3) | (patch == 4))


def run_one(args: tuple[int, bool]) -> dict:
    """Render and detect one pair; the per-image records."""
    seed, empty = args
    scene, occluded = _scene(seed, empty)
    t0 = time.perf_counter()
    pair = _STATE["renderer"].render(scene, seed)
    t_render = time.perf_counter() - t0
    det = _STATE["detector"].detect(pair.left, pair.right, scene.q_arm)
    rig = _STATE["rig"]
    out = {
        "seed": seed,
        "empty": empty,
        "occluded": occluded,
        "render_s": t_render,
        "arm_ms": det.arm_mask_ms,
        "images": [],
    }
    for side, d, cam, T_cam_camx, ct in (
        ("left", det.left, rig.left, np.eye(4), pair.truth.left),
        ("right", det.right, rig.right, pair.truth.T_cam_right, pair.truth.right),
    ):
        rec = {
            "side": side,
            "found": d.found,
            "stage": d.diagnostics.stage,
            "reason": d.diagnostics.reason,
            "times": d.diagnostics.times_ms,
        }
        if not empty and d.found:
            pt = pair.truth.pipes[0]
            T = invert_T(T_cam_camx)
            ap, ad = axis_in_camera(T, pt.axis_point, pt.axis_dir)
            tl = true_limb_lines(cam.K, ap, ad, pt.radius)
            assert d.lines is not None
            rec["errors"] = [
                line_errors(d.lines.upper.line, d.lines.upper.endpoints, tl[0]),
                line_errors(d.lines.lower.line, d.lines.lower.endpoints, tl[1]),
            ]
        if not empty:
            pt = pair.truth.pipes[0]
            T = invert_T(T_cam_camx)
            ap, ad = axis_in_camera(T, pt.axis_point, pt.axis_dir)
            axl = true_axis_line(cam.K, ap, ad)
            ends = []
            for i, e in enumerate(pt.end_points):
                e_c = T[:3, :3] @ e + T[:3, 3]
                if not _end_visible(cam, ct.labels, e_c):
                    continue
                tt = true_terminal_line(cam.K, e_c, ad if i == 1 else -ad, pt.radius)
                p_true = terminal_point(tt, axl)
                errs = [
                    float(np.linalg.norm(terminal_point(t.line, axl) - p_true))
                    for t in (d.lines.terminals if d.lines is not None else ())
                ]
                ends.append(min(errs) if errs else np.inf)
            rec["terminal_errors"] = ends
        out["images"].append(rec)
    return out


def summarize(condition: str, results: list[dict]) -> str:
    """The table of one condition, as Markdown."""
    pipe = [r for r in results if not r["empty"]]
    empty = [r for r in results if r["empty"]]
    imgs = [im for r in pipe for im in r["images"]]
    found = np.array([im["found"] for im in imgs])
    pair_found = np.array([all(im["found"] for im in r["images"]) for r in pipe])
    errs = np.array([e for im in imgs if "errors" in im for e in im["errors"]]).reshape(-1, 2)
    occl = [im for r in pipe if r["occluded"] for im in r["images"]]
    free = [im for r in pipe if not r["occluded"] for im in r["images"]]
    t_err = np.array([e for im in imgs for e in im.get("terminal_errors", [])])
    false = [im["found"] for r in empty for im in r["images"]]
    stages: dict[str, list[float]] = {}
    for r in results:
        for im in r["images"]:
            for k, v in im["times"].items():
                stages.setdefault(k, []).append(v)
    arm = [r["arm_ms"] / 2 for r in results]

    def pct(x: np.ndarray, q: float) -> str:
        return f"{np.percentile(x, q):.3f}" if len(x) else "-"

    def rate(xs: list | np.ndarray) -> str:
        xs = np.asarray(xs, bool)
        return f"{100 * xs.mean():.1f}% ({xs.sum()}/{len(xs)})" if len(xs) else "-"

    ok_t = t_err < TERMINAL_TOL_PX
    lines = [
        f"### {condition}",
        "",
        "| metric | value |",
        "|---|---|",
        f"| edge-pair detection, per image | {rate(found)} |",
        f"| edge-pair detection, both images of a pair | {rate(pair_found)} |",
        f"| ... pipe free of the arm / occluded by the arm | {rate([i['found'] for i in free])}"
        f" / {rate([i['found'] for i in occl])} |",
        f"| line angle error median / p95 [deg] | {pct(errs[:, 0], 50)} / {pct(errs[:, 0], 95)} |",
        f"| line distance error median / p95 [px] | {pct(errs[:, 1], 50)} / "
        f"{pct(errs[:, 1], 95)} |",
        f"| limbs off by > 2 px (wrong edge) | {rate(errs[:, 1] > 2.0)} |",
        f"| terminal detected (< {TERMINAL_TOL_PX:g} px) when the end is in view | {rate(ok_t)} |",
        f"| terminal point error median (detected) [px] | {pct(t_err[ok_t], 50)} |",
        f"| false detections on scenes without a pipe | {rate(false)} |",
    ]
    for k in ("resize", "grey", "roi", "edges"):
        if k in stages:
            lines.append(
                f"| time {k}, mean / p95 [ms per image] | "
                f"{np.mean(stages[k]):.2f} / {np.percentile(stages[k], 95):.2f} |"
            )
    lines.append(f"| time arm mask, mean [ms per image] | {np.mean(arm):.2f} |")
    total = [sum(im["times"].values()) for r in results for im in r["images"]]
    lines.append(
        f"| time total 2D, mean / p95 [ms per image] | {np.mean(total) + np.mean(arm):.2f}"
        f" / {np.percentile(total, 95) + np.mean(arm):.2f} |"
    )
    reasons: dict[str, int] = {}
    for im in imgs:
        if not im["found"]:
            key = (im["reason"] or "?").split(":")[0] + f" ({im['stage']})"
            reasons[key] = reasons.get(key, 0) + 1
    if reasons:
        lines.append(f"| misses by stage | {', '.join(f'{k}: {v}' for k, v in reasons.items())} |")
    return "\n".join(lines) + "\n"


def time_stages(condition: str, n: int, repeats: int = 5) -> str:
    """Stage times of the 2D detection alone, serially in this process (no renders running).

    The per-condition tables time the stages while two workers render, which on a 2-core
    machine inflates them; these are the steady-state figures.
    """
    _init(condition)
    scenes = [_scene(5000 + i, False)[0] for i in range(n)]
    rendered = [(sc, _STATE["renderer"].render(sc, 5000 + i)) for i, sc in enumerate(scenes)]
    stages: dict[str, list[float]] = {}
    for scene, pair in rendered:
        for _ in range(repeats):
            t0 = time.perf_counter()
            det = _STATE["detector"].detect(pair.left, pair.right, scene.q_arm)
            total = (time.perf_counter() - t0) * 1e3
            stages.setdefault("arm mask (both images)", []).append(det.arm_mask_ms)
            for d in (det.left, det.right):
                for k, v in d.diagnostics.times_ms.items():
                    stages.setdefault(f"{k} (per image)", []).append(v)
            stages.setdefault("stereo pair, all 2D stages", []).append(total)
    lines = [
        f"### stage times, {condition}: {n} pairs x {repeats}, one process, serial",
        "",
        "| stage | median [ms] | p95 [ms] |",
        "|---|---|---|",
    ]
    for k, v in stages.items():
        lines.append(f"| {k} | {np.median(v):.2f} | {np.percentile(v, 95):.2f} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--n", type=int, default=200, help="stereo pairs with a pipe per condition")
    ap.add_argument("--n-empty", type=int, default=None, help="pairs without a pipe (n / 4)")
    ap.add_argument("--conditions", nargs="+", default=["clear", "night", "slightly_turbid"])
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--seed0", type=int, default=1000)
    ap.add_argument("--out", type=Path, default=None, help="also write the tables here")
    ap.add_argument("--timing", type=int, default=10, help="pairs for the serial timing pass")
    args = ap.parse_args(argv)
    from tqdm import tqdm

    n_empty = args.n // 4 if args.n_empty is None else args.n_empty
    jobs = [(args.seed0 + i, False) for i in range(args.n)]
    jobs += [(args.seed0 + 100000 + i, True) for i in range(n_empty)]
    tables = [
        f"Command: `.venv/bin/python tools/bench_detect.py --n {args.n} --n-empty {n_empty} "
        f"--conditions {' '.join(args.conditions)}`\n"
    ]
    for cond in args.conditions if args.n > 0 else ():
        with ProcessPoolExecutor(args.workers, initializer=_init, initargs=(cond,)) as ex:
            results = list(tqdm(ex.map(run_one, jobs), total=len(jobs), desc=cond))
        table = summarize(cond, results)
        print(table, flush=True)
        tables.append(table)
    if args.timing > 0:
        table = time_stages(args.conditions[0], args.timing)
        print(table, flush=True)
        tables.append(table)
    if args.out is not None:
        args.out.write_text("\n".join(tables))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
