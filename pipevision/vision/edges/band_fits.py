"""Compiled tracked search of both limbs from their predictions (`track_limbs`).

`track_limbs` does `band_search._track_limbs` and `_fit_tracked` in one call: the stations
along each predicted limb, the ROI test on their inner side, one band pass for both limbs
(`band_kernels.band_pass`), per limb the detection's thresholds, the median offset, the two
Tukey fits (`kernels.tukey_line`) and the limb's extent and statistics
(`limbs.limb_from_points`). The terminals' searches are in `band_terminals`.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from pipevision.vision.edges import kernels as kern
from pipevision.vision.edges.band_kernels import band_pass, mask_at


@numba.njit(cache=True, nogil=True)
def _limb_fit(
    p: np.ndarray, st: np.ndarray, ok: np.ndarray, line: np.ndarray, n_in: np.ndarray,
    par: np.ndarray, n_need: int,
) -> tuple[int, int, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:  # fmt: skip
    """One limb from its pass's edges (`band_search._fit_tracked`, `limbs.limb_from_points`).

    Returns status (0, 2: too few edge samples, 3: too few points on the line), the edges
    kept, the line (3,), its inlier points (M, 2), ends (2, 2), (M, rms, median strength).
    """
    min_gradient, rel_gradient, min_coverage, tukey, min_points = (
        par[1], par[2], par[3], par[4], int(par[5]),
    )  # fmt: skip
    n = p.shape[0]
    fitted = line.copy()
    ends = np.zeros((2, 2))
    info = np.zeros(3)
    keep = ok.copy()
    n_ok = 0
    for i in range(n):
        n_ok += ok[i]
    if n_ok > 0:
        s_ok = np.empty(n_ok)
        q = 0
        for i in range(n):
            if ok[i]:
                s_ok[q] = st[i]
                q += 1
        thr = rel_gradient * np.median(s_ok)
        for i in range(n):
            keep[i] = ok[i] and st[i] >= min_gradient and st[i] >= thr
    n_keep = 0
    for i in range(n):
        n_keep += keep[i]
    if n_keep < max(n_need, min_coverage * n):
        return 2, n_keep, fitted, np.zeros((0, 2)), ends, info
    pts = np.empty((n_keep, 2))
    strength = np.empty(n_keep)
    r = np.empty(n_keep)
    q = 0
    for i in range(n):
        if keep[i]:
            pts[q, 0], pts[q, 1], strength[q] = p[i, 0], p[i, 1], st[i]
            r[q] = pts[q, 0] * line[0] + pts[q, 1] * line[1] + line[2]
            q += 1
    start = line.copy()
    start[2] = line[2] - np.median(r)
    fitted, _ = kern.tukey_line(pts, 2.0 * tukey, start, True, 4)
    fitted, _ = kern.tukey_line(pts, tukey, fitted, True, 4)
    if fitted[0] * n_in[0] + fitted[1] * n_in[1] < 0:
        fitted = -fitted
    # the limb's extent and statistics (`limbs.limb_from_points`)
    n_in_line = 0
    for i in range(n_keep):
        r[i] = pts[i, 0] * fitted[0] + pts[i, 1] * fitted[1] + fitted[2]
        n_in_line += abs(r[i]) < tukey
    if n_in_line < min_points:
        info[0] = n_in_line
        return 3, n_keep, fitted, np.zeros((0, 2)), ends, info
    inl = np.empty((n_in_line, 2))
    s_in = np.empty(n_in_line)
    lo, hi = np.inf, -np.inf
    res2 = 0.0
    q = 0
    for i in range(n_keep):
        if abs(r[i]) < tukey:
            inl[q, 0], inl[q, 1], s_in[q] = pts[i, 0], pts[i, 1], strength[i]
            fx, fy = pts[i, 0] - r[i] * fitted[0], pts[i, 1] - r[i] * fitted[1]  # the foot
            along = fx * fitted[1] - fy * fitted[0]
            if along < lo:
                lo, ends[0, 0], ends[0, 1] = along, fx, fy
            if along > hi:
                hi, ends[1, 0], ends[1, 1] = along, fx, fy
            res2 += r[i] * r[i]
            q += 1
    info[0], info[1], info[2] = n_in_line, math.sqrt(res2 / n_in_line), np.median(s_in)
    return 0, n_keep, fitted, inl, ends, info


@numba.njit(cache=True, nogil=True)
def track_limbs(
    bgr: np.ndarray,
    gains: np.ndarray,
    lens: np.ndarray,
    D: np.ndarray,
    roi: np.ndarray,
    roi_at: np.ndarray,
    arm: np.ndarray,
    has_arm: bool,
    scale: float,
    limbs: np.ndarray,
    axis: np.ndarray,
    a: np.ndarray,
    k: np.ndarray,
    par: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Both limbs near their predicted lines, one band pass for both (`band_search`).

    Args:
        bgr: (H, W, 3) uint8 raw image, C-contiguous.
        gains: (3,) float32 grey-world gains.
        lens: (4,) fx, fy, cx, cy.
        D: the radial-tangential distortion coefficients.
        roi: (h, w) bool ROI mask at ROI resolution, of the whole image or a part of it.
        roi_at: (4,) int where `roi` is: its first pixel (x, y), the image's width and height.
        arm: (h, w) bool arm mask at ROI resolution.
        has_arm: False: no arm.
        scale: ROI resolution / full resolution.
        limbs: (2, 3) the predicted limb lines (the pipe on their positive side).
        axis: (7,) the predicted axis frame o (2,), t (2,), m (2,) and the probe distance
            on the inner side [px].
        a: (A,) station positions along t [px].
        k: (K,) the band pass's sample offsets.
        par: (7,) min_chroma, min_gradient, rel_gradient, min_coverage, tukey_px,
            min_points, the fewest edge samples per limb.

    Returns:
        Per limb: status (2,) (0 found, 1 too few stations inside the ROI, 2 too few edge
        samples, 3 too few points on the line), counts (2, 2) (stations, edges kept), lines
        (2, 3), ends (2, 2, 2), info (2, 3) (inliers M, rms, median strength); the inliers of
        both (M0 + M1, 2) and the stations of both (n0 + n1, 2).
    """
    o, t, m, probe = axis[0:2], axis[2:4], axis[4:6], axis[6]
    n_need = int(par[6])
    A = a.shape[0]
    status = np.zeros(2, np.int64)
    counts = np.zeros((2, 2), np.int64)
    lines = np.zeros((2, 3))
    ends = np.zeros((2, 2, 2))
    info = np.zeros((2, 3))
    rows = np.empty((2, A, 2))
    inner = np.empty((2 * A, 2))
    for j in range(2):
        ln = limbs[j]
        den = ln[0] * m[0] + ln[1] * m[1]
        lo_ = ln[0] * o[0] + ln[1] * o[1] + ln[2]
        lt = ln[0] * t[0] + ln[1] * t[1]
        for i in range(A):
            s = -(lo_ + a[i] * lt) / den
            for c in range(2):
                rows[j, i, c] = o[c] + a[i] * t[c] + s * m[c]
                inner[j * A + i, c] = rows[j, i, c] + probe * ln[c]
    uv = kern.distort_radtan(inner, lens[0], lens[1], lens[2], lens[3], D)
    keep = np.empty(2 * A, np.bool_)
    for i in range(2 * A):
        keep[i] = mask_at(roi, roi_at, uv[i, 0], uv[i, 1], scale)
    for j in range(2):
        for i in range(A):
            counts[j, 0] += keep[j * A + i]
    n0, n1 = counts[0, 0], counts[1, 0]
    stations = np.empty((n0 + n1, 2))
    q = 0
    for j in range(2):
        for i in range(A):
            if keep[j * A + i]:
                stations[q, 0], stations[q, 1] = rows[j, i, 0], rows[j, i, 1]
                q += 1
    for j in range(2):
        if counts[j, 0] < n_need:
            status[j] = 1
    if status[0] or status[1]:
        return status, counts, lines, ends, info, np.zeros((0, 2)), stations
    # one pass for both limbs; a row outside the image keeps the station smoothing apart
    C = np.empty((n0 + n1 + 1, 2))
    N = np.empty((n0 + n1 + 1, 2))
    for i in range(n0 + n1 + 1):
        j = 0 if i <= n0 else 1
        src = i if i < n0 else i - 1
        for c in range(2):
            C[i, c] = stations[src, c] if i != n0 else -1e4
            N[i, c] = limbs[j, c]
    p, st, ok = band_pass(
        bgr, gains, lens, D, C, N, np.zeros(n0 + n1 + 1), k, arm, has_arm, scale, par[0], True
    )
    pts_all = np.empty((0, 2))
    for j in range(2):
        sl0 = 0 if j == 0 else n0 + 1
        sl1 = n0 if j == 0 else n0 + 1 + n1
        code, n_keep, fitted, inl, e, inf = _limb_fit(
            p[sl0:sl1], st[sl0:sl1], ok[sl0:sl1], limbs[j].copy(), limbs[j, :2].copy(),
            par, n_need,
        )  # fmt: skip
        status[j], counts[j, 1] = code, n_keep
        lines[j], ends[j], info[j] = fitted, e, inf
        pts_all = np.concatenate((pts_all, inl))
    return status, counts, lines, ends, info, pts_all, stations
