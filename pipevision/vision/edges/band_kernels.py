"""The compiled stages' shared types, the lens, mask look-ups and axis-frame geometry.

The settings the compiled stages share travel as `Settings` (the `EdgeConfig` fields by
name), an image as `Image` (with its `Lens`), their outcomes as `Outcome` (the reasons in
words: `REASONS`). `distort` applies the one lens model (`pipevision.lens_kernel`) to
pixels. `mask_points` gives the ROI pixels of the detection and of the tracked search,
`mask_at` looks one pixel up in a mask or a box of one, `arange` is numpy's; `axis_frame` is
the pipe's frame between two limbs, `box_extent` and `roi_fill` are the tracked search's band
box and ROI test (`pipevision.vision.edges.band_search`). An axis frame `oa` is (6,) o, t, m:
an origin, the direction along the pipe and the one across it [undistorted px].
"""

from __future__ import annotations

import math
from enum import IntEnum
from typing import NamedTuple

import numba
import numpy as np

from pipevision.lens_kernel import coefficients, distort_point


class Outcome(IntEnum):
    """Why a compiled stage found no line (FOUND: it did); `REASONS` words each."""

    FOUND = 0
    FEW_STATIONS = 1
    FEW_EDGES = 2
    FEW_ON_LINE = 3
    NARROW = 4
    AT_BORDER = 5
    NEAR_ARM = 6
    FEW_PASS_EDGES = 7
    FEW_INLIERS = 8
    WEAK = 9
    FEW_PROFILES = 10
    NO_OUTER_EDGE = 11


REASONS = {  # of a limb: {0} the profiles tried, {1} the edges kept, {2} the points on the line
    Outcome.FEW_STATIONS: "too few edge samples: {0} profiles inside the ROI",
    Outcome.FEW_EDGES: "too few edge samples: {1} of {0} profiles found an edge",
    Outcome.FEW_ON_LINE: "only {2} edge points agree on a line",
    Outcome.NARROW: "the pipe is narrower than 2 px at the end",
    Outcome.AT_BORDER: "the end's region leaves the image",
    Outcome.NEAR_ARM: "the arm mask is near the end",
    Outcome.FEW_PASS_EDGES: "fewer than 5 edges on a pass across the end",
    Outcome.FEW_INLIERS: "fewer than 5 edges near the end's outline",
    Outcome.WEAK: "the end's edge is weak against the background or the limbs",
    Outcome.FEW_PROFILES: "fewer than 5 of the end's wide profiles in view",
    Outcome.NO_OUTER_EDGE: "no outer edge on the end's summed profile",
}


class Lens(NamedTuple):
    """A camera's pinhole and distortion as the kernels take it (`profiles.lens_of`)."""

    fx: float
    fy: float
    cx: float
    cy: float
    D: np.ndarray  # (4,) equidistant, (5,) plumb_bob or (8,) rational_polynomial, float64
    fisheye: bool  # the equidistant model


class Image(NamedTuple):
    """One image searched, as the kernels take it (`profiles.SearchFrame.image`)."""

    bgr: np.ndarray  # (H, W, 3) uint8 raw full resolution, C-contiguous
    gains: np.ndarray  # (3,) float32 grey-world gains
    lens: Lens  # the full-resolution camera's
    scale: float  # ROI resolution / full resolution
    roi: np.ndarray  # (h, w) bool ROI mask, C-contiguous: the whole image or a box of it
    roi_at: np.ndarray  # (4,) int64 x, y of its first pixel, the image's width and height
    arm: np.ndarray  # (h, w) bool arm mask at ROI resolution ((1, 1) when there is none)
    has_arm: bool


class Settings(NamedTuple):
    """The `EdgeConfig` fields the compiled stages read (`profiles.settings_of`)."""

    sample_step_px: float
    min_chroma: float
    min_gradient: float
    rel_gradient: float
    min_coverage: float
    tukey_px: float
    min_points: int
    inner_px: float
    refine_px: float
    final_px: float
    noise_factor: float
    terminal_search_px: float
    terminal_search_width: float
    terminal_strong_fraction: float
    terminal_span: float
    terminal_min_ratio: float
    terminal_rel_gradient: float
    border_px: float
    arm_px: float
    rim_onset: float
    rim_reach_px: float


@numba.njit(cache=True, nogil=True)
def distort(lens: Lens, xu: np.ndarray) -> np.ndarray:
    """(M, 2) distorted pixels of (M, 2) undistorted ones (K frame), the lens's model.

    The model is `pipevision.lens_kernel.distort_point`, the one `pipevision.lens` applies.
    """
    c = coefficients(lens.D)
    out = np.empty((xu.shape[0], 2))
    for i in range(xu.shape[0]):
        x = (xu[i, 0] - lens.cx) / lens.fx
        y = (xu[i, 1] - lens.cy) / lens.fy
        xd, yd = distort_point(c, lens.fisheye, x, y)
        out[i, 0] = lens.fx * xd + lens.cx
        out[i, 1] = lens.fy * yd + lens.cy
    return out


@numba.njit(cache=True, nogil=True)
def arange(start: float, stop: float, step: float) -> np.ndarray:
    """np.arange(start, stop, step) as numpy fills it (start + i * (second - first))."""
    n = max(int(math.ceil((stop - start) / step)), 0)
    out = np.empty(n)
    delta = (start + step) - start
    for i in range(n):
        out[i] = start + i * delta
    if n > 0:
        out[0] = start
    return out


@numba.njit(cache=True, nogil=True)
def mask_points(mask: np.ndarray, lut: np.ndarray, most: int) -> np.ndarray:
    """(M, 2) float64 table entries `lut` (h, w, 2) of every step-th set pixel of `mask` (h, w).

    Row by row as np.nonzero orders them; step = max(1, count // most) (`limbs.roi_points`).
    """
    h, w = mask.shape
    count = mask.sum()
    step = max(1, count // most)
    out = np.empty(((count + step - 1) // step, 2))
    idx = 0
    q = 0
    for v in range(h):
        for u in range(w):
            if mask[v, u]:
                if idx % step == 0:
                    out[q, 0], out[q, 1] = lut[v, u, 0], lut[v, u, 1]
                    q += 1
                idx += 1
    return out


@numba.njit(cache=True, nogil=True)
def mask_at(mask: np.ndarray, at: np.ndarray, u: float, v: float, scale: float) -> bool:
    """The mask at the ROI-resolution pixel nearest to a full-resolution distorted one (u, v).

    `mask` (h, w) bool covers the ROI-resolution pixels from at[0], at[1] (x, y) of an image
    at[2] x at[3] (width, height) pixels (`scale` times the full resolution); the image is
    False outside it.
    """
    if np.isnan(u) or np.isnan(v):
        return False  # no pixel (int() of NaN is undefined)
    uu = int(min(max(np.rint((u + 0.5) * scale - 0.5), 0), at[2] - 1)) - at[0]
    vv = int(min(max(np.rint((v + 0.5) * scale - 0.5), 0), at[3] - 1)) - at[1]
    return 0 <= uu < mask.shape[1] and 0 <= vv < mask.shape[0] and mask[vv, uu]


@numba.njit(cache=True, nogil=True)
def in_roi(im: Image, xu: np.ndarray) -> np.ndarray:
    """(M,) bool: the image's ROI at the lens's images of (M, 2) undistorted pixels."""
    uv = distort(im.lens, xu)
    roi, at, scale = im.roi, im.roi_at, im.scale  # (out of the loop: no reference counting)
    out = np.empty(xu.shape[0], np.bool_)
    for i in range(xu.shape[0]):
        out[i] = mask_at(roi, at, uv[i, 0], uv[i, 1], scale)
    return out


@numba.njit(cache=True, nogil=True)
def axis_frame(limbs: np.ndarray, pts: np.ndarray) -> tuple[bool, np.ndarray, np.ndarray]:
    """The pipe's frame between two limb lines (2, 3), the pipe on their positive sides.

    Returns (valid, oa (6,), (4,) the limbs' offsets along m at o and the extent of `pts` (N, 2)
    along t about o): t along the bisector (t_u > 0, or t_u == 0 and t_v > 0), m = (-t_v, t_u),
    o the foot of the points' centroid on the bisector. Not valid: the limbs are (nearly)
    opposite lines, or one of them is far (> 72 deg) from parallel to the bisector.
    """
    oa, ext = np.zeros(6), np.zeros(4)
    mid = limbs[0] - limbs[1]  # both normals point into the pipe: across it
    n = math.hypot(mid[0], mid[1])
    if n < 1e-9:
        return False, oa, ext
    mid = mid / n
    t = np.array([mid[1], -mid[0]])
    t /= math.sqrt(t[0] * t[0] + t[1] * t[1])
    if t[0] < 0 or (t[0] == 0 and t[1] < 0):
        t = -t
    c = np.zeros(2)
    for i in range(pts.shape[0]):
        c += pts[i]
    c /= pts.shape[0]
    off = mid[0] * c[0] + mid[1] * c[1] + mid[2]
    oa[0], oa[1] = c[0] - off * mid[0], c[1] - off * mid[1]
    oa[2], oa[3], oa[4], oa[5] = t[0], t[1], -t[1], t[0]
    for j in range(2):
        ln = limbs[j]
        den = ln[0] * oa[4] + ln[1] * oa[5]
        if abs(den) < 0.3:
            return False, oa, ext
        ext[j] = -(ln[0] * oa[0] + ln[1] * oa[1] + ln[2]) / den
    ext[2], ext[3] = np.inf, -np.inf
    for i in range(pts.shape[0]):
        a = (pts[i, 0] - oa[0]) * t[0] + (pts[i, 1] - oa[1]) * t[1]
        ext[2], ext[3] = min(ext[2], a), max(ext[3], a)
    return True, oa, ext


@numba.njit(cache=True, nogil=True)
def box_extent(
    oa: np.ndarray, a_lim: np.ndarray, s_lim: np.ndarray, s_mid: float, lens: Lens
) -> np.ndarray:
    """The distorted extent of a box in the axis frame (`band_search.band_box`).

    The box spans a_lim (2,) along t and s_lim (2,) along m; its outline is sampled at 5
    points a side (the lens bends it). Returns (6,) u_min, v_min, u_max, v_max of the outline
    and u, v of o + s_mid m [full-resolution px].
    """
    o, t, m = oa[0:2], oa[2:4], oa[4:6]
    corners = np.empty((4, 2))
    for q, (i, j) in enumerate(((0, 0), (0, 1), (1, 1), (1, 0))):
        corners[q] = o + a_lim[i] * t + s_lim[j] * m
    pts = np.empty((21, 2))
    for q in range(4):
        nxt = (q + 1) % 4
        for f in range(5):
            pts[5 * q + f] = corners[q] + 0.25 * f * (corners[nxt] - corners[q])
    pts[20] = o + s_mid * m
    uv = distort(lens, pts)
    out = np.array([np.inf, np.inf, -np.inf, -np.inf, uv[20, 0], uv[20, 1]])
    for q in range(20):
        for c in range(2):
            out[c] = min(out[c], uv[q, c])
            out[2 + c] = max(out[2 + c], uv[q, c])
    return out


@numba.njit(cache=True, nogil=True)
def extent_across(
    R: np.ndarray, oa: np.ndarray, lo_s: float, hi_s: float
) -> tuple[int, float, float]:
    """How many of the points R (N, 2) lie between lo_s and hi_s along m, their extent along t."""
    n, lo, hi = 0, np.inf, -np.inf
    for i in range(R.shape[0]):
        dx, dy = R[i, 0] - oa[0], R[i, 1] - oa[1]
        if lo_s < dx * oa[4] + dy * oa[5] < hi_s:
            a = dx * oa[2] + dy * oa[3]
            n, lo, hi = n + 1, min(lo, a), max(hi, a)
    return n, lo, hi


@numba.njit(cache=True, nogil=True)
def roi_fill(
    im: Image, R: np.ndarray, oa: np.ndarray, s_lim: np.ndarray, s_frac: np.ndarray, step: float
) -> tuple[int, float, float, float]:
    """The ROI test of `band_search.search_bands`: (ROI points near the axis, a_lo, a_hi, fill).

    `R` (N, 2) are ROI points (undistorted px); near: between s_lim (2,) widened by half the
    width either side; a_lo, a_hi their extent along t; fill: the fraction of the grid every
    `step` along t over that extent, at s_lim[0] + s_frac (F,) x width across, that falls on
    the image's ROI (`mask_at`).
    """
    o, t, m = oa[0:2], oa[2:4], oa[4:6]
    width = s_lim[1] - s_lim[0]
    lo_s, hi_s = s_lim[0] - 0.5 * width, s_lim[1] + 0.5 * width
    n_near, lo, hi = extent_across(R, oa, lo_s, hi_s)
    if n_near < 10:
        return n_near, lo, hi, 0.0
    n_a = max(int(math.ceil((hi + 1e-9 - lo) / step)), 0)
    F = s_frac.shape[0]
    grid = np.empty((n_a * F, 2))
    for i in range(n_a):
        a = lo + i * step
        for j in range(F):
            s = s_lim[0] + s_frac[j] * width
            for c in range(2):
                grid[i * F + j, c] = o[c] + a * t[c] + s * m[c]
    return n_near, lo, hi, in_roi(im, grid).sum() / max(grid.shape[0], 1)
