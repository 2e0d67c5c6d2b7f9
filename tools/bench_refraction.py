"""Benchmark cameras behind flat ports: in-water pinhole calibration against the flat-port model.

    .venv/bin/python tools/bench_refraction.py [--n 12] [--views 15] [--seed 0] [--keep DIR]

1. The truth is `calib/sim_port` (two lenses 3.0 and 2.5 cm behind 10 mm acrylic ports, n 1.49,
   into water, n 1.335; `tools/make_sim_port.py`). An in-water checkerboard set is imaged
   through the ports at full resolution (1292x964, 0.6-1.6 m; `BoardImager`'s exact water rays,
   or with --rendered the renderer with the board on the arm) and calibrated once with
   `pipevision calibrate stereo ... --housing flat --air-calib calib/sim_port/air`: its
   left.yaml/right.yaml are the in-water pinhole calibration (what MARIS did, what `calibrate
   stereo` gives without --housing), its housing.yaml the flat-port model with the in-air lenses.
2. N seeded pipe scenes at 1-3 m (every third with the arm reaching over the pipe) are rendered
   through the ports and detected four ways: the in-water pinhole calibration, the calibrated
   flat-port model (as `Pipeline.from_calib` runs it: with both cameras the radius is estimated
   about the nominal one, `PipelineConfig.port_radius_sigma_m`), the same with the radius fixed,
   and the true flat-port model (the floor the 2D edges leave).
Errors as in tools/bench_pose.py: the axis angle, the distance of the true pipe centre from the
fitted axis line, the end point from the nearer true end-cap centre.
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
PORT = REPO / "calib" / "sim_port"


def calibrate(views: int, seed: int, folder: Path, rendered: bool) -> tuple[Path, float]:
    """Image an in-water board set through the true ports and calibrate it both ways.

    The views are drawn by `BoardImager` (the exact water rays, a lone board: fast), or with
    `rendered` by the full renderer (water, light, noise, the board on the arm: slow).
    """
    from pipevision.calib_files.housing import load_housing
    from pipevision.calibration.board_images import SyntheticSetConfig, write_board_stereo_set
    from pipevision.calibration.port_views import port_board_views
    from pipevision.cli import main
    from pipevision.sim.render.calibration_set import render_calibration_set, write_calibration_set

    t0 = time.perf_counter()
    truth = load_housing(PORT)
    cfg = SyntheticSetConfig(n_views=views, scale=1.0, seed=seed, range_m=(0.6, 1.6))
    if rendered:
        s = render_calibration_set(cfg, housing=truth, progress=True)
        write_calibration_set(s, folder / "images")
    else:
        rng = np.random.default_rng(seed)
        Ts = port_board_views(truth, cfg, views, rng)
        write_board_stereo_set(truth, Ts, cfg, folder / "images", rng, supersample=2)
    # the command a user runs (it prints the summary)
    code = main([
        "calibrate", "stereo", "--left", str(folder / "images" / "left_*.png"),
        "--right", str(folder / "images" / "right_*.png"), "--pattern", f"{cfg.cols}x{cfg.rows}",
        "--square", str(cfg.square_m), "--out", str(folder / "calib"), "--no-progress",
        "--housing", "flat", "--air-calib", str(PORT / "air"),
    ])  # fmt: skip
    if code != 0:
        raise SystemExit(f"calibrate stereo failed (exit {code})")
    return folder / "calib", time.perf_counter() - t0


def port_table(calib: Path) -> list[str]:
    """Recovered port parameters and stereo pose against the truth."""
    from pipevision.calib_files.housing import load_housing

    truth, est = load_housing(PORT), load_housing(calib)
    rows = ["| camera | d0 true [mm] | d0 recovered [mm] | error [mm] | normal error [deg] |",
            "|---|---|---|---|---|"]  # fmt: skip
    for side in ("left", "right"):
        t, e = getattr(truth, side).port, getattr(est, side).port
        ang = np.degrees(np.arccos(min(1.0, float(t.normal @ e.normal))))
        rows.append(f"| {side} | {t.d0_m * 1e3:.2f} | {e.d0_m * 1e3:.2f} | "
                    f"{(e.d0_m - t.d0_m) * 1e3:+.2f} | {ang:.3f} |")  # fmt: skip
    dT = np.linalg.inv(est.T_right_left) @ truth.T_right_left
    ang = np.degrees(np.arccos(np.clip((np.trace(dT[:3, :3]) - 1) / 2, -1, 1)))
    rows.append(f"\nT_right_left error: {np.linalg.norm(dT[:3, 3]) * 1e3:.2f} mm, {ang:.3f} deg")
    return rows


def evaluate(calib: Path, n: int, seed: int) -> list[str]:
    """Render N port scenes and detect them with the three models; the error table."""
    from pipevision.calib_files import load_stereo
    from pipevision.calib_files.housing import load_housing
    from pipevision.robot import RobotModel
    from pipevision.sim.render.renderer import Renderer
    from pipevision.sim.render.scenario import ScenarioConfig, random_scene
    from pipevision.vision.frame import StereoFrame
    from pipevision.vision.pipeline import Pipeline, PipelineConfig

    robot = RobotModel.load()
    truth = load_housing(PORT)
    renderer = Renderer(truth.lens_rig(), "clear", robot=robot, housing=truth)
    approx = load_stereo(calib)
    fixed_r = PipelineConfig(port_radius_sigma_m=None)
    models = {
        "in-water pinhole calibration": Pipeline(approx, robot=robot),
        "flat port, calibrated (air lenses)": Pipeline.from_calib(calib, robot=robot),
        "flat port, calibrated, radius fixed": Pipeline.from_calib(calib, fixed_r, robot=robot),
        "flat port, true model": Pipeline(load_stereo(PORT), robot=robot, housing=truth),
    }
    errs: dict[str, list[tuple[float, float, float]]] = {k: [] for k in models}
    found = {k: 0 for k in models}
    for i in range(n):
        arm = {"arm": "reach", "under_gripper": True} if i % 3 == 2 else {}
        cfg = ScenarioConfig(range_m=(1.0, 3.0), **arm)  # type: ignore[arg-type]
        scene = random_scene(np.random.default_rng(seed + i), robot.T_vehicle_cam, cfg=cfg)
        pair = renderer.render(scene, seed + i)
        frame = StereoFrame(pair.left, pair.right, i, q_arm=scene.q_arm,
                            gravity_cam=pair.truth.gravity_cam)  # fmt: skip
        tr = pair.truth.pipes[0]
        line = [f"scene {i + 1}/{n}: {np.linalg.norm(tr.axis_point):.2f} m"
                + (", arm over the pipe" if arm else "")]  # fmt: skip
        for name, pipe in models.items():
            det = pipe.process(frame)
            if det.axis is None:
                continue
            found[name] += 1
            u, p = det.axis.direction, det.axis.point
            w = tr.axis_point - p
            dist = float(np.linalg.norm(w - (w @ u) * u))
            ang = float(np.degrees(np.arccos(min(1.0, abs(u @ tr.axis_dir)))))
            end = np.nan
            if det.end is not None:
                end = float(min(np.linalg.norm(det.end.point - e) for e in tr.end_points))
            errs[name].append((ang, dist, end))
            short = ("pinhole", "flat calibrated", "flat r fixed", "flat true")[
                list(models).index(name)
            ]
            line.append(f"{short} {dist * 100:.2f}/{end * 100:.2f} cm ({det.axis.cameras_used})")
        print("; ".join(line), flush=True)
    rows = ["| model | detected | angle median [deg] | axis distance median / p95 [cm] | "
            "end error median / p95 [cm] | ends |", "|---|---|---|---|---|---|"]  # fmt: skip
    for name in models:
        a = np.array(errs[name]).reshape(-1, 3)
        e = a[np.isfinite(a[:, 2]), 2] * 100
        d = a[:, 1] * 100
        rows.append(
            f"| {name} | {found[name]}/{n} | {np.median(a[:, 0]):.3f} | "
            f"{np.median(d):.3f} / {np.percentile(d, 95):.3f} | "
            f"{np.median(e):.3f} / {np.percentile(e, 95):.3f} | {len(e)} |"
        )
    return rows


def main() -> None:
    """Calibrate, evaluate and print both tables."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--n", type=int, default=12, help="pipe scenes")
    ap.add_argument("--views", type=int, default=15, help="calibration views")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--keep", type=Path, default=None, help="keep the images and calibration")
    ap.add_argument("--rendered", action="store_true", help="render the board set (slow)")
    ap.add_argument("--calib", type=Path, default=None, help="reuse a calibration (--keep)/calib")
    args = ap.parse_args()
    folder = Path(tempfile.mkdtemp(prefix="bench_refraction_"))
    try:
        if args.calib is None:
            calib, t_cal = calibrate(args.views, args.seed, folder, args.rendered)
        else:
            calib, t_cal = args.calib, 0.0
        t0 = time.perf_counter()
        rows = evaluate(calib, args.n, 1000 + args.seed)
        t_eval = time.perf_counter() - t0
        print(f"\nPort parameters ({args.views} in-water views, calibration {t_cal:.0f} s):\n")
        print("\n".join(port_table(calib)))
        print(f"\nPose errors ({args.n} scenes at 1-3 m, 1292x964, clear; {t_eval:.0f} s):\n")
        print("\n".join(rows))
        if args.keep is not None:
            shutil.copytree(folder, args.keep, dirs_exist_ok=True)
    finally:
        shutil.rmtree(folder, ignore_errors=True)


if __name__ == "__main__":
    main()
