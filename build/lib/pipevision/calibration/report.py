"""Calibration reports: JSON documents, PNG plots and the one-screen summaries the CLI prints."""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import cv2
import matplotlib
import numpy as np
from matplotlib.figure import Figure

from pipevision.calibration.corners import Board
from pipevision.calibration.intrinsics import CalibConfig, MonoCalibration
from pipevision.calibration.stereo_calib import StereoCalibration
from pipevision.calibration.system_calib import SystemCalibration
from pipevision.camera import CameraModel
from pipevision.transforms import rotation_angle

GOOD_RMS_PX, FAIR_RMS_PX = 0.5, 1.0  # reprojection RMS grades
GOOD_COVERAGE, FAIR_COVERAGE = 0.6, 0.35  # fraction of the image the board has covered
GOOD_BOARD_MM, FAIR_BOARD_MM = 5.0, 10.0  # system calibration: median board position error


def _arr(a: np.ndarray) -> list[Any]:
    return np.asarray(a, float).tolist()


def coverage_fraction(corners: Sequence[np.ndarray], size: tuple[int, int]) -> float:
    """Fraction of the image area inside at least one view's board outline (convex hull)."""
    w, h = size
    scale = 0.25
    mask = np.zeros((max(int(h * scale), 1), max(int(w * scale), 1)), np.uint8)
    for c in corners:
        hull = cv2.convexHull((np.asarray(c, np.float32).reshape(-1, 2) * scale).astype(np.int32))
        cv2.fillConvexPoly(mask, hull, 1)
    return float(mask.mean())


def grade(value: float, good: float, fair: float) -> str:
    """'good', 'fair' or 'poor' for a figure where smaller is better."""
    return "good" if value <= good else ("fair" if value <= fair else "poor")


def _grade_coverage(c: float) -> str:
    return "good" if c >= GOOD_COVERAGE else ("fair" if c >= FAIR_COVERAGE else "poor")


def _camera_doc(mono: MonoCalibration, cam: CameraModel, corners: Sequence[np.ndarray]) -> dict:
    return {
        "image_size": list(cam.size),
        "K": _arr(cam.K),
        "D": _arr(cam.D),
        "distortion_model": cam.distortion_model,
        "mono_rms_px": mono.rms_px,
        "std_fx_fy_cx_cy_px": _arr(mono.std_K),
        "std_D": _arr(mono.std_D),
        "coverage": coverage_fraction(corners, cam.size),
    }


def stereo_report(cal: StereoCalibration, board: Board, config: CalibConfig) -> dict[str, Any]:
    """The stereo calibration as a JSON-ready document."""
    rig = cal.rig
    bad = set(cal.outliers)
    return {
        "kind": "stereo",
        "board": {"cols": board.cols, "rows": board.rows, "square_m": board.square_m},
        "distortion_model": config.distortion_model,
        "fix_k3": config.fix_k3,
        "fix_intrinsics": config.fix_intrinsics,
        "stereo_rms_px": cal.rms_px,
        "baseline_m": rig.baseline,
        "T_right_left": _arr(rig.T_right_left),
        "relative_rotation_deg": float(
            np.degrees(rotation_angle(np.eye(3), rig.T_right_left[:3, :3]))
        ),
        "left": _camera_doc(cal.left, rig.left, cal.corners_left),
        "right": _camera_doc(cal.right, rig.right, cal.corners_right),
        "pairs": [
            {
                "left": lp,
                "right": rp,
                "stereo_rms_left_px": float(cal.per_view_rms_px[i, 0]),
                "stereo_rms_right_px": float(cal.per_view_rms_px[i, 1]),
                "mono_rms_left_px": float(cal.left.per_view_rms_px[i]),
                "mono_rms_right_px": float(cal.right.per_view_rms_px[i]),
                "outlier": (lp, rp) in bad,
            }
            for i, (lp, rp) in enumerate(cal.pairs)
        ],
        "skipped": [{"left": lp, "right": rp, "reason": why} for lp, rp, why in cal.skipped],
        "outliers": [{"left": lp, "right": rp} for lp, rp in cal.outliers],
        "dropped": [{"left": lp, "right": rp} for lp, rp in cal.dropped],
    }


def plot_per_view(cal: StereoCalibration, path: str | Path) -> None:
    """Bar chart of each pair's stereo RMS error, left and right, outliers marked."""
    n = len(cal.pairs)
    fig = Figure(figsize=(max(6.0, 0.35 * n + 2), 3.6), dpi=100)
    ax = fig.add_subplot()
    x = np.arange(n)
    ax.bar(x - 0.2, cal.per_view_rms_px[:, 0], 0.4, label="left")
    ax.bar(x + 0.2, cal.per_view_rms_px[:, 1], 0.4, label="right")
    ax.axhline(cal.rms_px, color="k", lw=1, ls="--", label=f"overall {cal.rms_px:.3f} px")
    bad = set(cal.outliers)
    names = [os.path.basename(lp) for lp, _ in cal.pairs]
    ax.set_xticks(x, names, rotation=60, ha="right", fontsize=7)
    for i, pair in enumerate(cal.pairs):
        if pair in bad:
            ax.get_xticklabels()[i].set_color("red")
    ax.set_ylabel("RMS reprojection error [px]")
    ax.set_title("Per-pair stereo error (red: outlier)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path)


def plot_coverage(
    corners: Sequence[np.ndarray], size: tuple[int, int], path: str | Path, title: str
) -> None:
    """Every view's corners and board outline over the image frame."""
    w, h = size
    fig = Figure(figsize=(6.4, 6.4 * h / w + 0.6), dpi=100)
    ax = fig.add_subplot()
    cmap = matplotlib.colormaps["viridis"]
    for i, c in enumerate(corners):
        c = np.asarray(c).reshape(-1, 2)
        color = cmap(i / max(len(corners) - 1, 1))
        hull = cv2.convexHull(c.astype(np.float32)).reshape(-1, 2)
        ax.fill(hull[:, 0], hull[:, 1], color=color, alpha=0.08)
        ax.plot(c[:, 0], c[:, 1], ".", ms=2, color=color)
    ax.set_xlim(-0.5, w - 0.5)
    ax.set_ylim(h - 0.5, -0.5)
    ax.set_aspect("equal")
    cov = coverage_fraction(corners, size)
    ax.set_title(f"{title}: {len(corners)} views, {100 * cov:.0f}% of the image covered")
    fig.tight_layout()
    fig.savefig(path)


def stereo_summary(cal: StereoCalibration, board: Board, files: Sequence[str]) -> str:
    """The one-screen summary of a stereo calibration."""
    rig = cal.rig
    n_all = len(cal.pairs) + len(cal.skipped) + len(cal.dropped)
    lines = [
        f"stereo calibration: {len(cal.pairs)} of {n_all} pairs used, {len(cal.skipped)} "
        f"skipped (no board), {len(cal.dropped)} dropped as outliers",
        f"board {board.cols}x{board.rows} inner corners, {board.square_m:g} m squares; model "
        f"{rig.left.distortion_model}",
        "",
        f"{'camera':8s}{'fx':>10s}{'fy':>10s}{'cx':>9s}{'cy':>9s}{'mono RMS':>10s}"
        f"{'coverage':>10s}",
    ]
    for name, mono, cam, corners in (
        ("left", cal.left, rig.left, cal.corners_left),
        ("right", cal.right, rig.right, cal.corners_right),
    ):
        cov = coverage_fraction(corners, cam.size)
        lines.append(
            f"{name:8s}{cam.fx:10.2f}{cam.fy:10.2f}{cam.cx:9.2f}{cam.cy:9.2f}"
            f"{mono.rms_px:8.3f}px{100 * cov:9.0f}%"
        )
        lines.append(f"{'  +/-':8s}{mono.std_K[0]:10.2f}{mono.std_K[1]:10.2f}"
                     f"{mono.std_K[2]:9.2f}{mono.std_K[3]:9.2f}")  # fmt: skip
    ang = np.degrees(rotation_angle(np.eye(3), rig.T_right_left[:3, :3]))
    lines += [
        "",
        f"stereo RMS {cal.rms_px:.3f} px ({grade(cal.rms_px, GOOD_RMS_PX, FAIR_RMS_PX)}), "
        f"baseline {rig.baseline:.4f} m, right camera turned {ang:.2f} deg",
    ]
    cov = min(
        coverage_fraction(cal.corners_left, rig.left.size),
        coverage_fraction(cal.corners_right, rig.right.size),
    )
    lines.append(
        f"coverage {100 * cov:.0f}% ({_grade_coverage(cov)})"
        + ("" if cov >= GOOD_COVERAGE else ": add views with the board near the image corners")
    )
    for lp, rp, why in cal.skipped:
        lines.append(f"skipped  {os.path.basename(lp)} / {os.path.basename(rp)}: {why}")
    dropped = set(cal.dropped)
    for lp, rp in cal.outliers:
        verb = "dropped" if (lp, rp) in dropped else "outlier (kept; --drop-outliers drops it)"
        lines.append(f"{verb}  {os.path.basename(lp)} / {os.path.basename(rp)}")
    lines.append("wrote " + ", ".join(files))
    return "\n".join(lines)


def system_report(cal: SystemCalibration, board: Board) -> dict[str, Any]:
    """The system calibration as a JSON-ready document."""
    r = cal.result
    mount_cam = "base" if r.arrangement == "eye-to-hand" else "link"
    mount_board = "link" if r.arrangement == "eye-to-hand" else "base"
    bad = set(cal.outliers)
    return {
        "kind": "system",
        "arrangement": r.arrangement,
        "method": r.method,
        "refined": r.refined,
        "board": {"cols": board.cols, "rows": board.rows, "square_m": board.square_m},
        f"T_{mount_cam}_cam": _arr(r.T_mount_cam),
        f"T_{mount_board}_board": _arr(r.T_mount_board),
        "std_t_m": _arr(r.std_t_m),
        "std_rotvec_rad": _arr(r.std_rotvec_rad),
        "camera": {"K": _arr(cal.camera.K), "D": _arr(cal.camera.D)},
        "intrinsics_rms_px": cal.intrinsics_rms_px,
        "board_error_m": {
            "median": float(np.median(r.board_error_m)),
            "max": float(np.max(r.board_error_m)),
        },
        "board_spread_m": {
            "median": float(np.median(r.board_spread_m)),
            "max": float(np.max(r.board_spread_m)),
        },
        "board_angle_deg": {
            "median": float(np.degrees(np.median(r.board_angle_rad))),
            "max": float(np.degrees(np.max(r.board_angle_rad))),
        },
        "views": [
            {
                "image": p,
                "board_error_m": float(r.board_error_m[i]),
                "board_angle_deg": float(np.degrees(r.board_angle_rad[i])),
                "reprojection_rms_px": float(r.reprojection_rms_px[i]),
                "outlier": p in bad,
            }
            for i, p in enumerate(cal.paths)
        ],
        "skipped": [{"image": p, "reason": why} for p, why in cal.skipped],
        "dropped": list(cal.dropped),
        "other_methods": cal.alternatives,
    }


def plot_board_errors(cal: SystemCalibration, path: str | Path) -> None:
    """Bar chart of each view's board position error [mm], outliers marked."""
    r = cal.result
    n = len(cal.paths)
    fig = Figure(figsize=(max(6.0, 0.3 * n + 2), 3.6), dpi=100)
    ax = fig.add_subplot()
    bad = set(cal.outliers)
    colors = ["tab:red" if p in bad else "tab:blue" for p in cal.paths]
    ax.bar(np.arange(n), 1000 * r.board_error_m, color=colors)
    ax.axhline(1000 * np.median(r.board_error_m), color="k", lw=1, ls="--", label="median")
    ax.set_xticks(np.arange(n), [os.path.basename(p) for p in cal.paths], rotation=60,
                  ha="right", fontsize=7)  # fmt: skip
    ax.set_ylabel("board centre error [mm]")
    ax.set_title("Board seen by the camera vs. by the arm kinematics, per view")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path)


def system_summary(
    cal: SystemCalibration, files: Sequence[str], T_vehicle_cam: np.ndarray | None
) -> str:
    """The one-screen summary of a system calibration."""
    r = cal.result
    med = 1000 * float(np.median(r.board_error_m))
    n_all = len(cal.paths) + len(cal.skipped) + len(cal.dropped)
    mount = "base" if r.arrangement == "eye-to-hand" else "wrist link"
    t = r.T_mount_cam[:3, 3]
    lines = [
        f"system calibration ({r.arrangement}, {r.method}"
        f"{' + reprojection refinement' if r.refined else ''}): {len(cal.paths)} of {n_all} "
        f"images used, {len(cal.skipped)} skipped (no board), {len(cal.dropped)} dropped",
        f"camera in the {mount}: t = ({t[0]:+.4f}, {t[1]:+.4f}, {t[2]:+.4f}) m"
        + (
            " +/- ({:.1f}, {:.1f}, {:.1f}) mm, {:.3f} deg".format(
                *(1000 * r.std_t_m), np.degrees(np.linalg.norm(r.std_rotvec_rad))
            )
            if r.refined
            else ""
        ),
    ]
    if T_vehicle_cam is not None:
        tv = T_vehicle_cam[:3, 3]
        lines.append(f"camera in the vehicle: t = ({tv[0]:+.4f}, {tv[1]:+.4f}, {tv[2]:+.4f}) m")
    if cal.intrinsics_rms_px is not None:
        lines.append(f"intrinsics calibrated from these images: RMS {cal.intrinsics_rms_px:.3f} px")
    lines += [
        f"board centre error over views: median {med:.1f} mm, max "
        f"{1000 * np.max(r.board_error_m):.1f} mm ({grade(med, GOOD_BOARD_MM, FAIR_BOARD_MM)}); "
        f"orientation median {np.degrees(np.median(r.board_angle_rad)):.2f} deg",
        f"board centre spread about its mean over views: median "
        f"{1000 * np.median(r.board_spread_m):.1f} mm, "
        f"max {1000 * np.max(r.board_spread_m):.1f} mm",
        f"reprojection RMS per view: median {np.nanmedian(r.reprojection_rms_px):.2f} px",
        "other solvers (unrefined), median board error: "
        + ", ".join(
            f"{k} {1000 * v['median_board_error_m']:.1f} mm" for k, v in cal.alternatives.items()
        ),
    ]
    dropped = set(cal.dropped)
    for p in cal.outliers:
        verb = "dropped" if p in dropped else "outlier (kept; --drop-outliers drops it)"
        lines.append(f"{verb}  {os.path.basename(p)}")
    for p, why in cal.skipped:
        lines.append(f"skipped  {os.path.basename(p)}: {why}")
    lines.append("wrote " + ", ".join(files))
    return "\n".join(lines)
