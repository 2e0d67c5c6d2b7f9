"""Report, summary and plot of a flat-port calibration beside its in-water pinhole one."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from pipevision.calibration.flat_port import FlatPortCalibration
from pipevision.calibration.report import FAIR_RMS_PX, GOOD_RMS_PX, grade
from pipevision.calibration.stereo_calib import StereoCalibration
from pipevision.housing import RefractiveCamera


def _port_doc(cam: RefractiveCamera, d0_sigma: float, normal_sigma_deg: float) -> dict[str, Any]:
    n = cam.port.normal
    return {
        "d0_m": cam.port.d0_m,
        "d0_sigma_m": d0_sigma,
        "normal": n.tolist(),
        "tilt_deg": float(np.degrees(np.arccos(min(1.0, n[2])))),
        "normal_sigma_deg": normal_sigma_deg,
        "thickness_m": cam.port.thickness_m,
        "n_glass": cam.port.n_glass,
        "n_water": cam.port.n_water,
        "lens_fx_fy_cx_cy": [cam.lens.fx, cam.lens.fy, cam.lens.cx, cam.lens.cy],
        "lens_D": cam.lens.D.tolist(),
    }


def flat_port_report(flat: FlatPortCalibration, cal: StereoCalibration) -> dict[str, Any]:
    """The `flat_port` section of report.json: ports, residuals beside the pinhole ones."""
    h = flat.housing
    return {
        "model": "flat_port",
        "lens_source": "estimated in water" if flat.lens_estimated else "in-air calibration",
        "rms_px": flat.rms_px,
        "verdict": grade(flat.rms_px, GOOD_RMS_PX, FAIR_RMS_PX),
        "pinhole_rms_px": cal.rms_px,
        "per_view_rms_px": flat.per_view_rms_px.tolist(),
        "left": _port_doc(h.left, flat.d0_sigma_m[0], flat.normal_sigma_deg[0]),
        "right": _port_doc(h.right, flat.d0_sigma_m[1], flat.normal_sigma_deg[1]),
        "T_right_left": h.T_right_left.tolist(),
        "baseline_m": float(np.linalg.norm(h.T_right_left[:3, 3])),
        "warnings": list(flat.warnings),
        "evaluations": flat.n_evaluations,
    }


def flat_port_summary(flat: FlatPortCalibration, cal: StereoCalibration) -> str:
    """Lines for the one-screen summary: the ports and the refraction residuals."""
    h = flat.housing
    lines = [
        f"flat ports (lenses {'estimated in water' if flat.lens_estimated else 'from air'}): "
        f"refracted RMS {flat.rms_px:.3f} px ({grade(flat.rms_px, GOOD_RMS_PX, FAIR_RMS_PX)}; "
        f"in-water pinhole {cal.rms_px:.3f} px)"
    ]
    for side, cam, s_d, s_n in (
        ("left", h.left, flat.d0_sigma_m[0], flat.normal_sigma_deg[0]),
        ("right", h.right, flat.d0_sigma_m[1], flat.normal_sigma_deg[1]),
    ):
        tilt = float(np.degrees(np.arccos(min(1.0, cam.port.normal[2]))))
        lines.append(
            f"  {side} port: d0 {cam.port.d0_m * 1e3:.2f} +- {s_d * 1e3:.2f} mm, "
            f"tilt {tilt:.2f} +- {s_n:.2f} deg"
        )
    lines += [f"WARNING: {w}" for w in flat.warnings]
    return "\n".join(lines)


def plot_flat_port_residuals(
    flat: FlatPortCalibration, cal: StereoCalibration, path: str | Path
) -> None:
    """Per-pair RMS of the flat-port model beside the in-water pinhole model's."""
    n = len(cal.pairs)
    fig = Figure(figsize=(max(6.0, 0.35 * n + 2), 3.6), dpi=100)
    ax = fig.add_subplot()
    x = np.arange(n)
    ax.bar(x - 0.3, cal.per_view_rms_px.mean(axis=1), 0.3, label="pinhole (mean L/R)")
    ax.bar(x, flat.per_view_rms_px[:, 0], 0.3, label="flat port, left")
    ax.bar(x + 0.3, flat.per_view_rms_px[:, 1], 0.3, label="flat port, right")
    ax.set_xticks(x, [os.path.basename(lp) for lp, _ in cal.pairs], rotation=60, ha="right",
                  fontsize=7)  # fmt: skip
    ax.set_ylabel("RMS reprojection error [px]")
    ax.set_title("Per-pair refraction residuals")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
