"""Measure the calibration figures quoted in docs/calibration.md.

    .venv/bin/python tools/bench_calib.py            # real data sets and a rendered set
    .venv/bin/python tools/bench_calib.py --no-render

Real data: ../shared/data/opencv_stereo (OpenCV's 13 stereo pairs) and
../shared/data/handeye_tabb1 (Tabb & Ahmad Yousef's eye-in-hand data set 1, every third image).
Synthetic: an in-water set from the renderer (board on the wrist, arm moving) with known truth.
"""

from __future__ import annotations

import argparse
import glob
import json
import tempfile
import time
from pathlib import Path

import numpy as np

from pipevision.calib_files import load_system_extrinsics
from pipevision.calibration.arm_poses import load_pose_file
from pipevision.calibration.board_images import SyntheticSetConfig
from pipevision.calibration.corners import Board
from pipevision.calibration.intrinsics import CalibConfig
from pipevision.calibration.stereo_calib import calibrate_stereo_files
from pipevision.calibration.system_calib import SystemConfig, calibrate_system_files
from pipevision.calibration.workflow import ArmInput, run_stereo, run_system
from pipevision.sim.render.calibration_set import render_calibration_set, write_calibration_set
from pipevision.transforms import rotation_angle

DATA = Path(__file__).resolve().parents[1] / ".." / "shared" / "data"


def opencv_stereo() -> dict:
    d = DATA / "opencv_stereo"
    out = {}
    modes = {
        "default": CalibConfig(),
        "opencv_reference": CalibConfig(subpix_window_px=11, check_grid=False, fix_k3=False),
    }
    for name, cfg in modes.items():
        t = time.perf_counter()
        cal = calibrate_stereo_files(
            glob.glob(str(d / "left*.jpg")), glob.glob(str(d / "right*.jpg")),
            Board(9, 6, 1.0), cfg, progress=False,
        )  # fmt: skip
        out[name] = {
            "pairs_used": len(cal.pairs),
            "stereo_rms_px": round(cal.rms_px, 4),
            "mono_rms_px": [round(cal.left.rms_px, 4), round(cal.right.rms_px, 4)],
            "baseline_squares": round(cal.rig.baseline, 4),
            "left_fx_px": round(cal.rig.left.fx, 2),
            "outliers": [Path(lp).name for lp, _ in cal.outliers],
            "seconds": round(time.perf_counter() - t, 2),
        }
    return out


def tabb() -> dict:
    d = DATA / "handeye_tabb1"
    Ts = load_pose_file(d / "robot_cali.txt", "T_gripper_base", "mm")
    t = time.perf_counter()
    cal = calibrate_system_files(
        sorted(glob.glob(str(d / "image*.png"))), Ts, Board(8, 6, 0.0285),
        SystemConfig(arrangement="eye-in-hand"), progress=False,
    )  # fmt: skip
    r = cal.result
    return {
        "images_used": len(cal.paths),
        "intrinsics_rms_px": round(float(cal.intrinsics_rms_px or np.nan), 4),
        "median_board_error_mm": round(1000 * float(np.median(r.board_error_m)), 2),
        "max_board_error_mm": round(1000 * float(np.max(r.board_error_m)), 2),
        "median_board_spread_mm": round(1000 * float(np.median(r.board_spread_m)), 2),
        "cam_offset_from_gripper_mm": round(1000 * float(np.linalg.norm(r.T_mount_cam[:3, 3])), 1),
        "std_t_mm": [round(1000 * float(x), 1) for x in r.std_t_m],
        "unrefined_median_board_error_mm": {
            k: round(1000 * v["median_board_error_m"], 2) for k, v in cal.alternatives.items()
        },
        "seconds": round(time.perf_counter() - t, 2),
    }


def _pose_error(est: np.ndarray, true: np.ndarray) -> tuple[float, float]:
    dt = 1000 * float(np.linalg.norm(est[:3, 3] - true[:3, 3]))
    return round(dt, 3), round(float(np.degrees(rotation_angle(est[:3, :3], true[:3, :3]))), 4)


def rendered(n_views: int, seed: int, condition: str) -> dict:
    cfg = SyntheticSetConfig(n_views=n_views, seed=seed, condition=condition)
    t = time.perf_counter()
    s = render_calibration_set(cfg)
    t_render = time.perf_counter() - t
    board = Board(cfg.cols, cfg.rows, cfg.square_m)
    with tempfile.TemporaryDirectory() as tmp:
        folder = write_calibration_set(s, Path(tmp) / "set")
        cal, _ = run_stereo(
            str(folder / "left_*.png"), str(folder / "right_*.png"), board,
            Path(tmp) / "calib", progress=False,
        )  # fmt: skip
        out: dict = {"views": n_views, "condition": condition, "render_seconds": round(t_render, 1)}
        for side in ("left", "right"):
            est, true = getattr(cal.rig, side), getattr(s.rig, side)
            out[f"{side}_fx_fy_error_pct"] = [
                round(100 * (est.fx / true.fx - 1), 4), round(100 * (est.fy / true.fy - 1), 4)
            ]  # fmt: skip
            out[f"{side}_cx_cy_error_px"] = [round(est.cx - true.cx, 3), round(est.cy - true.cy, 3)]
        out["stereo_rms_px"] = round(cal.rms_px, 4)
        out["T_right_left_error_mm_deg"] = _pose_error(cal.rig.T_right_left, s.rig.T_right_left)
        for method, W in (("chain", str(folder / "board_transform.txt")), ("park", None)):
            sys_out = Path(tmp) / f"sys_{method}"
            run_system(
                str(folder / "left_*.png"), ArmInput(joints=str(folder / "joints.csv")), board,
                sys_out, SystemConfig(method=method), calib=str(Path(tmp) / "calib"),
                board_transform=W, progress=False,
            )  # fmt: skip
            ext = load_system_extrinsics(sys_out / "system_extrinsics.yaml")
            out[f"T_base_cam_error_mm_deg_{method}"] = _pose_error(ext.T_base_cam, s.T_base_cam)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--no-render", action="store_true", help="skip the rendered set")
    ap.add_argument("--views", type=int, default=15, help="views of the rendered set")
    ap.add_argument("--seed", type=int, default=0, help="seed of the rendered set")
    ap.add_argument("--condition", default="clear", help="water condition of the rendered set")
    args = ap.parse_args()
    report = {}
    if (DATA / "opencv_stereo").is_dir():
        report["opencv_stereo"] = opencv_stereo()
    if (DATA / "handeye_tabb1").is_dir():
        report["handeye_tabb1"] = tabb()
    if not args.no_render:
        report["rendered"] = rendered(args.views, args.seed, args.condition)
    print(json.dumps(report, indent=1))


if __name__ == "__main__":
    main()
