"""Compiled tracked searches: both limbs from their predictions, a predicted terminal.

`track_limbs` does `band_search._track_limbs` and `_fit_tracked` in one call: the stations
along each predicted limb, the ROI test on their inner side, one band pass for both limbs
(`band_kernels.band_pass`), per limb the detection's thresholds, the median offset, the two
Tukey fits (`kernels.tukey_line`) and the limb's extent and statistics
(`limbs.limb_from_points`). `terminal_pass` does a predicted terminal's checks (the end
region inside the image, clear of the arm), its pass along the axis and the robust quadratic
through its edges (`band_kernels.tukey_quadratic_ne`), and the tangent at the apex
(`terminals._terminal` and `_outline` with one pass).
"""

from __future__ import annotations

import math

import numba
import numpy as np

from pipevision.vision.edges import kernels as kern
from pipevision.vision.edges.band_kernels import band_pass, tukey_quadratic_ne


@numba.njit(cache=True, nogil=True)
def _arange(start: float, stop: float, step: float) -> np.ndarray:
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
def _across(line: np.ndarray, o: np.ndarray, t: np.ndarray, m: np.ndarray, a: float) -> float:
    """S where the line crosses o + a t + s m (`terminals._across`)."""
    px, py = o[0] + a * t[0], o[1] + a * t[1]
    return -(line[0] * px + line[1] * py + line[2]) / (line[0] * m[0] + line[1] * m[1])


@numba.njit(cache=True, nogil=True)
def terminal_pass(
    bgr: np.ndarray,
    gains: np.ndarray,
    lens: np.ndarray,
    D: np.ndarray,
    arm: np.ndarray,
    has_arm: bool,
    scale: float,
    limbs: np.ndarray,
    frame_oa: np.ndarray,
    lin: np.ndarray,
    k: np.ndarray,
    par: np.ndarray,
) -> tuple[int, np.ndarray, np.ndarray, np.ndarray]:
    """A predicted terminal's checks, pass and quadratic (`terminals._terminal`, tracked).

    Args:
        bgr: (H, W, 3) uint8 raw image (as `band_pass`).
        gains: (3,) float32 grey-world gains.
        lens: (4,) fx, fy, cx, cy.
        D: the distortion coefficients.
        arm: (h, w) bool arm mask at ROI resolution.
        has_arm: False: no arm.
        scale: ROI resolution / full resolution.
        limbs: (2, 3) the upper and lower limb lines.
        frame_oa: (7,) o (2,), t_out (2,) (out of the pipe), m (2,), a_end (the predicted
            apex along t_out).
        lin: (S,) station fractions across the width (np.linspace(-1, 1, S)).
        k: (K,) the pass's sample offsets (+- band and two extra samples each end).
        par: (8,) terminal_span, terminal_search_px, terminal_search_width, border_px, arm_px,
            min_chroma, tukey_px, the least strength (terminal_rel_gradient x the weaker limb).

    Returns:
        status (0 found; 1 narrower than 2 px, 2 at the border, 3 near the arm, 4 fewer than
        5 edges, 5 fewer than 5 inliers, 6 too weak), the line (3,), its ends (2, 2) and
        (n_inliers, rms [px], strength).
    """
    o, t, m, a_end = frame_oa[0:2], frame_oa[2:4], frame_oa[4:6], frame_oa[6]
    span, search_px, search_w, border, arm_px, min_chroma, tukey, weakest = (
        par[0], par[1], par[2], par[3], par[4], par[5], par[6], par[7],
    )  # fmt: skip
    line = np.zeros(3)
    ends = np.zeros((2, 2))
    info = np.zeros(3)
    s_u = _across(limbs[0], o, t, m, a_end)
    s_l = _across(limbs[1], o, t, m, a_end)
    s_mid, half = 0.5 * (s_u + s_l), 0.5 * abs(s_u - s_l)
    if half < 1.0:
        return 1, line, ends, info
    H, W = bgr.shape[0], bgr.shape[1]
    # the end region, out to the search range and across the full width, must be in view
    reach = max(search_px, search_w * 2.0 * half)
    along = np.array([-2.0 * half, 0.0, reach + border])
    grid = np.empty((9, 2))
    for i in range(3):
        for j in range(3):
            sj = s_mid + (j - 1.0) * (half + border)
            for c in range(2):
                grid[3 * i + j, c] = o[c] + (a_end + along[i]) * t[c] + sj * m[c]
    uv = kern.distort_radtan(grid, lens[0], lens[1], lens[2], lens[3], D)
    for i in range(9):
        u, v = uv[i, 0], uv[i, 1]
        if u < border or v < border or u > W - 1 - border or v > H - 1 - border:
            return 2, line, ends, info
    if has_arm:
        h, w = arm.shape
        al = _arange(-2.0 * half, reach + arm_px, 2.0)
        ac = _arange(-half - arm_px, half + arm_px + 1e-9, 2.0)
        g2 = np.empty((len(al) * len(ac), 2))
        for i in range(len(al)):
            for j in range(len(ac)):
                for c in range(2):
                    g2[i * len(ac) + j, c] = o[c] + (a_end + al[i]) * t[c] + (s_mid + ac[j]) * m[c]
        uv2 = kern.distort_radtan(g2, lens[0], lens[1], lens[2], lens[3], D)
        for i in range(uv2.shape[0]):
            uu = int(min(max(np.rint((uv2[i, 0] + 0.5) * scale - 0.5), 0), w - 1))
            vv = int(min(max(np.rint((uv2[i, 1] + 0.5) * scale - 0.5), 0), h - 1))
            if arm[vv, uu]:
                return 3, line, ends, info
    S = lin.shape[0]
    s = np.empty(S)
    centres = np.empty((S, 2))
    normals = np.empty((S, 2))
    for i in range(S):
        s[i] = s_mid + lin[i] * span * half
        for c in range(2):
            centres[i, c] = o[c] + a_end * t[c] + s[i] * m[c]
            normals[i, c] = -t[c]
    p, strength, ok = band_pass(
        bgr, gains, lens, D, centres, normals, np.zeros(S), k, arm, has_arm, scale,
        min_chroma, False,
    )  # fmt: skip
    n_ok = 0
    for i in range(S):
        n_ok += ok[i]
    if n_ok < 5:
        return 4, line, ends, info
    x = np.empty(n_ok)
    y = np.empty(n_ok)
    st = np.empty(n_ok)
    q = 0
    for i in range(S):
        if ok[i]:
            x[q] = s[i] - s_mid
            y[q] = (p[i, 0] - o[0]) * t[0] + (p[i, 1] - o[1]) * t[1] - a_end
            st[q] = strength[i]
            q += 1
    coef, inl = tukey_quadratic_ne(x, y, tukey)
    n_in = 0
    for i in range(n_ok):
        n_in += inl[i]
    if n_in < 5:
        return 5, line, ends, info
    st_in = np.empty(n_in)
    res2 = 0.0
    q = 0
    for i in range(n_ok):
        if inl[i]:
            st_in[q] = st[i]
            r = y[i] - ((coef[0] * x[i] + coef[1]) * x[i] + coef[2])
            res2 += r * r
            q += 1
    st_med = np.median(st_in)
    if st_med < weakest:
        return 6, line, ends, info
    # the outline's apex (clipped to the stations' span) and the tangent there
    c2, c1 = coef[0], coef[1]
    lim = span * half
    s_star = -c1 / (2.0 * c2) if abs(c2) > 1e-9 else 0.0
    s_star = min(max(s_star, -lim), lim)
    slope = c1 + 2.0 * c2 * s_star
    a_star = (c2 * s_star + c1) * s_star + coef[2]
    P = np.empty(2)
    d = np.empty(2)
    for c in range(2):
        P[c] = o[c] + (a_end + a_star) * t[c] + (s_mid + s_star) * m[c]
        d[c] = m[c] + slope * t[c]
    dn = math.sqrt(d[0] ** 2 + d[1] ** 2)
    d /= dn
    nx, ny = -d[1], d[0]
    if -(nx * t[0] + ny * t[1]) < 0:  # the normal points into the pipe (along -t_out)
        nx, ny = -nx, -ny
    line[0], line[1], line[2] = nx, ny, -(nx * P[0] + ny * P[1])
    for c in range(2):
        ends[0, c] = P[c] - lim * d[c]
        ends[1, c] = P[c] + lim * d[c]
    info[0], info[1], info[2] = n_in, math.sqrt(res2 / n_in), st_med
    return 0, line, ends, info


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
        roi: (h, w) bool ROI mask at ROI resolution.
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
    h, w = roi.shape
    keep = np.empty(2 * A, np.bool_)
    for i in range(2 * A):
        uu = int(min(max(np.rint((uv[i, 0] + 0.5) * scale - 0.5), 0), w - 1))
        vv = int(min(max(np.rint((uv[i, 1] + 0.5) * scale - 0.5), 0), h - 1))
        keep[i] = roi[vv, uu]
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
