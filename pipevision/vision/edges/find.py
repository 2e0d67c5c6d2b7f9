"""Pipe contour lines in one image: the two long edges (limbs) and the terminals, sub-pixel.

Lines live in the UNDISTORTED pixel frame of the camera's K (`pipevision.vision.edges.types`),
signed with the pipe on their positive side. Per candidate ROI blob, best first:

1. Coarse limb lines from the blob and its hull outline (`pipevision.vision.edges.limbs`).
2. Fine, at full resolution: colour profiles across each coarse line, sampled from the raw
   image through the lens model (`pipevision.vision.edges.profiles`); the innermost strong material
   edge of the summed profiles, then two narrow per-profile passes and a Tukey line fit.
3. The two limbs checked against each other (near parallel, enclosing a pipe), split into
   upper and lower (`pipevision.vision.edges.types.split_upper_lower`).
4. Terminals at the ends that are neither at the border nor next to the arm: the apex tangent
   of the end cap's outline (`pair_limbs`, compiled in `band_terminals`).

This module is the public home of the edge stage: `find_pipe_lines` and the names it returns
(`Line2D`, `PipeLines`, `EdgeConfig`, `EdgeResult`), and the helpers tests and tools use.
"""

from __future__ import annotations

from functools import lru_cache

import cv2
import numpy as np

from pipevision.camera import CameraModel
from pipevision.vision.edges import band_terminals as bt
from pipevision.vision.edges.limbs import (
    blob_points,
    fit_limb,
    fit_line_robust,
    hull_points,
    roi_points,
)
from pipevision.vision.edges.profiles import SearchFrame, settings_of, undistortion_table
from pipevision.vision.edges.types import (
    EdgeConfig,
    EdgeResult,
    Line2D,
    PipeLines,
    angle_between_lines_deg,
    canonical_axis_direction,
    split_upper_lower,
)

__all__ = [
    "EdgeConfig",
    "EdgeResult",
    "Line2D",
    "PipeLines",
    "find_pipe_lines",
    "fit_line_robust",
    "pair_limbs",
    "undistortion_table",
]


def find_pipe_lines(
    bgr: np.ndarray,
    gains: np.ndarray,
    camera: CameraModel,
    roi_mask: np.ndarray,
    blob_hulls: list[np.ndarray] | tuple[np.ndarray, ...],
    arm_mask: np.ndarray | None = None,
    cfg: EdgeConfig | None = None,
) -> EdgeResult:
    """The limbs and terminals of the pipe in one image.

    Args:
        bgr: (H, W, 3) uint8 raw image at full resolution (the camera's size).
        gains: (3,) grey-world gains applied to every sample.
        camera: the full-resolution camera model.
        roi_mask: (h, w) bool ROI at reduced resolution (h / H = the ROI scale).
        blob_hulls: candidate blobs' (N, 2) hulls at ROI resolution, best first.
        arm_mask: optional (h, w) bool arm mask at ROI resolution (with its margin).
        cfg: settings; defaults to `EdgeConfig()`.

    Returns:
        An `EdgeResult`: the lines of the first blob that gives a valid limb pair, or the
        reasons every blob failed.
    """
    cfg = cfg or EdgeConfig()
    scale = roi_mask.shape[1] / camera.width
    arm_near = None  # the arm's 2-px neighbourhood: the blob outlines' points there are cut
    if arm_mask is not None and arm_mask.any():
        arm_near = cv2.dilate(arm_mask.astype(np.uint8), np.ones((5, 5), np.uint8)) > 0
    frame = SearchFrame(bgr, np.asarray(gains, float), camera, scale, roi_mask, arm_mask, arm_near)
    lut = undistortion_table(camera, round(scale, 6))
    reasons = []
    for i, hull in enumerate(blob_hulls):
        lines, why = _lines_of_blob(frame, hull, lut, cfg)
        if lines is not None:
            return EdgeResult(lines, None, i)
        reasons.append(f"blob {i}: {why}")
    if not reasons:
        return EdgeResult(None, "no ROI blob to search", -1)
    return EdgeResult(None, "no edge pair: " + "; ".join(reasons), -1)


def _lines_of_blob(
    frame: SearchFrame, hull: np.ndarray, lut: np.ndarray, cfg: EdgeConfig
) -> tuple[PipeLines | None, str]:
    P = blob_points(hull, frame.roi.shape, lut)
    if len(P) < 10:
        return None, f"{len(P)} pixels"
    c = P.mean(axis=0)
    evals, evecs = np.linalg.eigh(np.cov((P - c).T))
    elong = float(np.sqrt(evals[1] / max(evals[0], 1e-9)))
    if elong < cfg.min_elongation:
        return None, f"not elongated (axes ratio {elong:.2f} < {cfg.min_elongation})"
    t = canonical_axis_direction(evecs[:, 1])
    m = np.array([-t[1], t[0]])
    H = hull_points(hull, lut, frame.arm_near)
    if len(H) < 8:
        return None, "blob outline is all on the border or the arm"
    s_h, a_h = (H - c) @ m, (H - c) @ t
    a_p = (P - c) @ t
    lo, hi = float(a_p.min()), float(a_p.max())
    width = float(np.median(s_h[s_h > 0]) - np.median(s_h[s_h < 0])) if len(H) else 0.0
    trim = max(cfg.end_trim * width, 2.0)
    mid = (a_h > lo + trim) & (a_h < hi - trim)
    coarse = []
    for side in (1.0, -1.0):
        Q = H[mid & (side * s_h > 0)]
        if len(Q) < 4:
            return None, "blob outline too short for a coarse edge"
        # start from the blob's direction through the outline's median offset
        q0 = c + float(np.median((Q - c) @ m)) * m
        line, _ = fit_line_robust(Q, 4.0, np.array([m[0], m[1], -m @ q0]))
        n_in = -side * m  # the pipe lies towards the axis
        if line[:2] @ n_in < 0:
            line = -line
        coarse.append(line)
    # stations over the whole ROI near this pipe (blobs split by the arm join up here)
    R = roi_points(frame.roi, lut)
    s_r, a_r = (R - c) @ m, (R - c) @ t
    near = np.abs(s_r) < max(width, 4.0)
    if near.any():
        lo, hi = min(lo, float(a_r[near].min())), max(hi, float(a_r[near].max()))
    found = []
    for k, line in enumerate(coarse):
        n_in = line[:2]
        tl = np.array([line[1], -line[0]])
        tl = tl if tl @ t > 0 else -tl
        x0 = c - (c @ line[:2] + line[2]) * line[:2]  # foot of the centroid on the line
        base = (x0 - c) @ t
        a_rng = (lo + trim - base, hi - trim - base)
        probe = min(max(0.3 * width, 2.0), 8.0)
        limb, why = fit_limb(frame, x0, tl, n_in, a_rng, probe, width, cfg)
        if limb is None:
            return None, f"{'lower' if k == 0 else 'upper'} side: {why}"
        found.append(limb)
    return pair_limbs(frame, found[0], found[1], R, cfg)


def pair_limbs(
    frame: SearchFrame,
    l1: Line2D,
    l2: Line2D,
    R: np.ndarray,
    cfg: EdgeConfig,
    predicted_terminals: tuple[np.ndarray, ...] = (),
    band_px: float = 6.0,
) -> tuple[PipeLines | None, str]:
    """Check two limbs against each other; find the terminals.

    `R` (N, 2) are undistorted full-resolution pixels of the ROI: the ends searched are the
    extreme ones of those between the limbs, that are neither cut by the border nor next to
    the arm (`band_terminals.find_terminals`). At an end with one of `predicted_terminals`
    (3,) (tracking), narrow passes around it are made first (+- `band_px`); the detection's
    search runs at that end when they find nothing. The terminals come strongest first.
    """
    ang = angle_between_lines_deg(l1.line, l2.line)
    if ang > cfg.max_pair_angle_deg:
        return None, f"limbs {ang:.1f} deg from parallel (max {cfg.max_pair_angle_deg})"
    up, lo = split_upper_lower(l1.line, l2.line)
    upper, lower = (l1, l2) if np.array_equal(up, l1.line) else (l2, l1)
    mid_u, mid_l = upper.endpoints.mean(axis=0), lower.endpoints.mean(axis=0)
    d_ul = float(lower.line @ np.append(mid_u, 1.0))
    d_lu = float(upper.line @ np.append(mid_l, 1.0))
    width = 0.5 * (d_ul + d_lu)
    if not (d_ul > 0 and d_lu > 0) or width < cfg.min_width_px:
        return None, f"limbs do not enclose a pipe (width {width:.1f} px)"
    weakest = cfg.terminal_rel_gradient * min(upper.contrast, lower.contrast)
    count, lines, ends, info = bt.find_terminals(
        frame.image, np.array([upper.line, lower.line], float),
        np.concatenate([upper.endpoints, lower.endpoints]).astype(float),
        np.ascontiguousarray(R, dtype=float), np.array(predicted_terminals, float).reshape(-1, 3),
        _fractions(cfg.terminal_stations), float(band_px), weakest, settings_of(cfg),
    )  # fmt: skip
    terminals = [Line2D(lines[i], ends[i], int(info[i, 0]), float(info[i, 1]), float(info[i, 2]))
                 for i in range(count)]  # fmt: skip
    terminals.sort(key=lambda ln: -ln.contrast)
    return PipeLines(upper, lower, tuple(terminals), width), ""


@lru_cache(maxsize=4)
def _fractions(n: int) -> np.ndarray:
    """np.linspace(-1, 1, n): where the stations lie across the width."""
    lin = np.linspace(-1.0, 1.0, n)
    lin.setflags(write=False)
    return lin
