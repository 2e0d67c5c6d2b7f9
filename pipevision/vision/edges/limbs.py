"""Limb finding: coarse lines from the ROI blob, then fine sub-pixel fits of the two limbs.

Coarse: the blob's pixels (looked up in a cached undistortion table) give the pipe's direction
(principal axis); the hull's points on each side, away from the ends, a line per limb. Fine
(`pipevision.vision.edges.find` describes the passes): profiles summed per segment, then
`band_fits.refine_limb`'s narrow per-profile passes and Tukey line fits.
"""

from __future__ import annotations

import cv2
import numpy as np

from pipevision.errors import ArgumentError
from pipevision.vision.edges import band_fits as bf
from pipevision.vision.edges import band_kernels as bk
from pipevision.vision.edges import kernels as kern
from pipevision.vision.edges import rim
from pipevision.vision.edges.profiles import SearchFrame, offsets_of, settings_of
from pipevision.vision.edges.types import EdgeConfig, Line2D


def fit_line_robust(
    pts: np.ndarray, tukey_px: float, init: np.ndarray | None = None, iterations: int = 4
) -> tuple[np.ndarray, np.ndarray]:
    """Tukey-weighted total least-squares line through (N, 2) points.

    Starts from `init` (3,) when given, else from the unweighted fit. Returns the line (3,),
    a^2 + b^2 = 1, sign arbitrary, and the (N,) bool inliers |r| < tukey_px.
    """
    pts = np.ascontiguousarray(pts, dtype=float)
    start = np.zeros(3) if init is None else np.asarray(init, float)
    line, fitted = bf.tukey_line(pts, float(tukey_px), start, init is not None, iterations)
    if not fitted:
        raise ArgumentError("fit_line_robust needs at least 2 points")
    return line, np.abs(pts @ line[:2] + line[2]) < tukey_px


def aggregate_offsets(
    frame: SearchFrame,
    centres: np.ndarray,
    normal: np.ndarray,
    window: tuple[float, float],
    cfg: EdgeConfig,
) -> tuple[np.ndarray, np.ndarray] | None:
    """Edge offsets from the coarse line, from profiles summed over a few segments.

    Profile i covers centres[i] + k * normal for k in `window` = (k_out, k_in) [px]. Summing
    the aligned profiles of a segment (MARIS' histogram) averages noise and smears grout lines
    that cross at an angle; the limb is the innermost strong peak of the sum (on a shaded
    cylinder's ramp: the rim's darkening outside it, `rim.rim_onset`). Returns (points
    (S, 2) on the edge at each segment's middle, their strengths) or None.
    """
    k, n = offsets_of(window, cfg.sample_step_px), len(centres)
    normals = np.ascontiguousarray(np.broadcast_to(normal, (n, 2)), dtype=float)
    vals, g, valid = kern.profiles(frame.image, centres, normals, np.zeros(n), k)
    k = k[2:-2]
    idx = np.flatnonzero(valid)
    if len(idx) < cfg.min_points:
        return None
    n_seg = int(np.clip(len(idx) // 20, 1, 4))
    groups = np.array_split(idx, n_seg)
    G = np.array([g[grp].mean(axis=0) for grp in groups])
    V = np.array([vals[grp].mean(axis=0) for grp in groups])
    allowed = kern.material_mask(V, cfg.sample_step_px, cfg.min_chroma)
    t, strength, ok = kern.pick_peaks(
        k, G, kern.INNER, cfg.strong_fraction, 4, cfg.noise_factor, allowed, True
    )
    rim.rim_onset(k, G, V, t, ok, cfg.rim_onset, cfg.rim_reach_px)
    if not ok.any():
        return None
    mids = np.array([centres[grp].mean(axis=0) for grp in groups])
    return (mids + t[:, None] * normal)[ok], strength[ok]


def fit_limb(
    frame: SearchFrame,
    x0: np.ndarray,
    t: np.ndarray,
    n_in: np.ndarray,
    a_range: tuple[float, float],
    probe_px: float,
    width: float,
    cfg: EdgeConfig,
) -> tuple[Line2D | None, str]:
    """Fine fit of one limb near the coarse line x0 + a t, the pipe towards n_in."""
    a = np.arange(a_range[0], a_range[1] + 1e-9, cfg.station_step_px)
    centres = x0 + a[:, None] * t
    keep = bk.in_roi(frame.image, centres + probe_px * n_in)
    centres = centres[keep]
    n_try = len(centres)
    if n_try < cfg.min_points:
        return None, f"only {n_try} profiles have the ROI on their inner side"
    wide = (-max(cfg.search_px, cfg.search_width * width), cfg.inner_px)
    agg = aggregate_offsets(frame, centres, n_in, wide, cfg)
    if agg is None:
        return None, f"too few of {n_try} profiles are clear of the arm and the border"
    seg_pts, _ = agg
    # segments agreeing with the median offset from the coarse line fix its offset and,
    # when two or more agree, its direction; a segment on clutter is left out
    offs = (seg_pts - x0) @ n_in
    mid = float(np.median(offs))
    agree = np.abs(offs - mid) <= cfg.segment_agree_px
    if agree.sum() >= 2:
        line, _ = fit_line_robust(seg_pts[agree], 1e9)
    else:
        line = np.array([n_in[0], n_in[1], -n_in @ (x0 + mid * n_in)])
    if line[:2] @ n_in < 0:
        line = -line
    # the narrow passes around it (`band_fits.refine_limb`)
    found = bf.refine_limb(
        frame.image, np.ascontiguousarray(centres, dtype=float), np.asarray(n_in, float), line,
        np.array((cfg.refine_px, cfg.final_px)), n_try, cfg.min_points, settings_of(cfg),
    )  # fmt: skip
    return limb_of(*found, n_try)


def limb_of(
    code: int, n_keep: int, line: np.ndarray, pts: np.ndarray, ends: np.ndarray,
    info: np.ndarray, n_try: int,
) -> tuple[Line2D | None, str]:  # fmt: skip
    """The `Line2D` of a compiled limb fit's outputs, or None and the reason in words."""
    if code != bk.Outcome.FOUND:
        return None, bk.REASONS[bk.Outcome(code)].format(n_try, n_keep, int(info[0]))
    return Line2D(line, ends, int(info[0]), float(info[1]), float(info[2]), pts), ""


def blob_points(blob_hull: np.ndarray, shape: tuple[int, int], lut: np.ndarray) -> np.ndarray:
    """(N, 2) undistorted full-resolution pixels of (at most ~4000 of) the filled hull's."""
    x0, y0 = blob_hull.min(axis=0)
    x1, y1 = blob_hull.max(axis=0) + 1
    sub = np.zeros((y1 - y0, x1 - x0), np.uint8)
    cv2.fillConvexPoly(sub, blob_hull - [x0, y0], 1)
    return bk.mask_points(sub.view(bool), lut[y0:y1, x0:x1], 4000)


def hull_points(blob_hull: np.ndarray, lut: np.ndarray, arm_near: np.ndarray | None) -> np.ndarray:
    """(N, 2) undistorted full-resolution pixels along the hull outline, ~1 ROI px apart.

    Outline points on the image border or next to the arm are left out: there the blob is
    cut, and its outline is no limb.
    """
    poly = blob_hull.astype(float)
    seg = np.roll(poly, -1, axis=0) - poly
    n = np.maximum(np.ceil(np.linalg.norm(seg, axis=1)).astype(int), 1)
    edge = np.repeat(np.arange(len(poly)), n)
    frac = (np.arange(n.sum()) - np.repeat(np.cumsum(n) - n, n)) / np.repeat(n, n)
    pts = poly[edge] + seg[edge] * frac[:, None]
    h, w = lut.shape[:2]
    u = np.clip(np.rint(pts[:, 0]).astype(int), 0, w - 1)
    v = np.clip(np.rint(pts[:, 1]).astype(int), 0, h - 1)
    keep = (u > 1) & (v > 1) & (u < w - 2) & (v < h - 2)
    if arm_near is not None:
        keep &= ~arm_near[v, u]
    return lut[v[keep], u[keep]].astype(float)


def roi_points(roi: np.ndarray, lut: np.ndarray) -> np.ndarray:
    """(N, 2) undistorted full-resolution pixels of (at most ~6000 of) the ROI's pixels."""
    return bk.mask_points(roi if roi.dtype == bool else roi != 0, lut, 6000)
