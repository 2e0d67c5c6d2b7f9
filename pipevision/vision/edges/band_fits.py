"""Compiled fits: robust lines and quadratics, and the limb fit of detection and tracking.

`tukey_line` and `tukey_quadratic` are the robust fits of limbs and end-cap outlines. The limb
fit is one for both modes: `strong_edges` (the edges a pass keeps), `limb_stats` (the limb's
extent and statistics), `refine_limb` (per-profile passes around a line, each followed by a
Tukey fit: the detection's two narrow passes, the tracked search's extra one after a wide
band) and `track_limbs` (both limbs of a tracked image from one band pass). Outcomes are
`band_kernels.Outcome` values.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from pipevision.vision.edges.band_kernels import Image, Outcome, Settings, arange, in_roi
from pipevision.vision.edges.kernels import edge_pass


@numba.njit(cache=True, nogil=True)
def tukey_line(
    pts: np.ndarray, tukey_px: float, init: np.ndarray, has_init: bool, iterations: int
) -> tuple[np.ndarray, bool]:
    """Tukey-weighted total least-squares line (3,) through (N, 2) points; (line, fitted).

    Each iteration weights the points by the biweight of their distance from the previous
    line (all ones without one), then takes the weighted centroid and the direction of the
    largest weighted scatter. Stops early when every weight is zero.
    """
    n = pts.shape[0]
    line = init.copy()
    have = has_init
    w = np.empty(n)
    for _ in range(iterations):
        if have:
            tot = 0.0
            for i in range(n):
                r = (pts[i, 0] * line[0] + pts[i, 1] * line[1] + line[2]) / tukey_px
                w[i] = max(1.0 - r * r, 0.0) ** 2
                tot += w[i]
            if tot < 1e-6:
                break
        else:
            w[:] = 1.0
        sw, cx, cy = 0.0, 0.0, 0.0
        for i in range(n):
            sw += w[i]
            cx += w[i] * pts[i, 0]
            cy += w[i] * pts[i, 1]
        cx, cy = cx / sw, cy / sw
        sxx, syy, sxy = 0.0, 0.0, 0.0
        for i in range(n):
            dx, dy = pts[i, 0] - cx, pts[i, 1] - cy
            sxx += w[i] * dx * dx
            syy += w[i] * dy * dy
            sxy += w[i] * dx * dy
        phi = 0.5 * math.atan2(2.0 * sxy, sxx - syy)  # direction of the largest scatter
        a, b = -math.sin(phi), math.cos(phi)
        line[0], line[1], line[2] = a, b, -(a * cx + b * cy)
        have = True
    return line, have


@numba.njit(cache=True, nogil=True)
def solve_quadratic(x: np.ndarray, y: np.ndarray, w: np.ndarray) -> tuple[np.ndarray, bool]:
    """Weighted least squares y = c2 x^2 + c1 x + c0 over (N,) x, y, w; (coef (3,), solved).

    The normal equations in x / s (s the largest |x|, so every entry is O(1)), solved by
    Cholesky; False when they are singular (fewer than three distinct weighted abscissae).
    """
    n = x.shape[0]
    sc = 0.0
    for i in range(n):
        sc = max(sc, abs(x[i]))
    sc = sc if sc > 0 else 1.0
    S = np.zeros(5)  # sums of w u^p, p = 0..4
    b = np.zeros(3)  # sums of w u^p y, p = 0..2
    for i in range(n):
        u, up = x[i] / sc, w[i]
        for p in range(5):
            S[p] += up
            if p < 3:
                b[p] += up * y[i]
            up *= u
    # Cholesky of [[S4, S3, S2], [S3, S2, S1], [S2, S1, S0]] for (c2 s^2, c1 s, c0)
    tol = 1e-12 * max(S[0], 1e-300)
    d0 = S[4]
    if d0 <= tol:
        return np.zeros(3), False
    L00 = math.sqrt(d0)
    L10, L20 = S[3] / L00, S[2] / L00
    d1 = S[2] - L10 * L10
    if d1 <= tol:
        return np.zeros(3), False
    L11 = math.sqrt(d1)
    L21 = (S[1] - L20 * L10) / L11
    d2 = S[0] - L20 * L20 - L21 * L21
    if d2 <= tol:
        return np.zeros(3), False
    L22 = math.sqrt(d2)
    z0 = b[2] / L00
    z1 = (b[1] - L10 * z0) / L11
    z2 = (b[0] - L20 * z0 - L21 * z1) / L22
    x2 = z2 / L22
    x1 = (z1 - L21 * x2) / L11
    x0 = (z0 - L10 * x1 - L20 * x2) / L00
    return np.array([x0 / (sc * sc), x1 / sc, x2]), True


@numba.njit(cache=True, nogil=True)
def tukey_quadratic(x: np.ndarray, y: np.ndarray, tukey: float) -> tuple[np.ndarray, np.ndarray]:
    """Tukey-weighted least squares y = c2 x^2 + c1 x + c0 over (N,) x, y; (coef (3,), inliers).

    Six reweighted solves (`solve_quadratic`; a singular one keeps the last coefficients,
    zeros at first), stopping early when the weights sum to less than 3; inliers are
    |residual| < tukey.
    """
    n = x.shape[0]
    w = np.ones(n)
    coef = np.zeros(3)
    r = np.empty(n)
    for _ in range(6):
        c, solved = solve_quadratic(x, y, w)
        if solved:
            coef = c
        tot = 0.0
        for i in range(n):
            r[i] = (y[i] - (x[i] ** 2 * coef[0] + x[i] * coef[1] + coef[2])) / tukey
            w[i] = max(1.0 - r[i] * r[i], 0.0) ** 2
            tot += w[i]
        if tot < 3:
            break
    return coef, np.abs(y - (x**2 * coef[0] + x * coef[1] + coef[2])) < tukey


@numba.njit(cache=True, nogil=True)
def strong_edges(st: np.ndarray, ok: np.ndarray, s: Settings) -> np.ndarray:
    """(N,) bool: the pass's edges at least min_gradient and rel_gradient x their median."""
    if not ok.any():
        return ok.copy()
    thr = s.rel_gradient * np.median(st[ok])
    return ok & (st >= s.min_gradient) & (st >= thr)


@numba.njit(cache=True, nogil=True)
def limb_stats(
    pts: np.ndarray, strength: np.ndarray, line: np.ndarray, s: Settings
) -> tuple[int, np.ndarray, np.ndarray, np.ndarray]:
    """A fitted limb's (outcome, inlier points (M, 2), ends (2, 2), (M, rms, median strength)).

    Inliers are within tukey_px of the line; the ends are the extreme feet of them on it.
    """
    r = pts[:, 0] * line[0] + pts[:, 1] * line[1] + line[2]
    inl = np.abs(r) < s.tukey_px
    M = inl.sum()
    info = np.array([M, 0.0, 0.0])
    ends = np.zeros((2, 2))
    if M < s.min_points:
        return Outcome.FEW_ON_LINE, np.zeros((0, 2)), ends, info
    lo, hi = np.inf, -np.inf
    for i in np.flatnonzero(inl):
        fx, fy = pts[i, 0] - r[i] * line[0], pts[i, 1] - r[i] * line[1]  # the foot
        along = fx * line[1] - fy * line[0]
        if along < lo:
            lo, ends[0, 0], ends[0, 1] = along, fx, fy
        if along > hi:
            hi, ends[1, 0], ends[1, 1] = along, fx, fy
    info[1], info[2] = math.sqrt(np.sum(r[inl] ** 2) / M), np.median(strength[inl])
    return Outcome.FOUND, pts[inl], ends, info


@numba.njit(cache=True, nogil=True)
def _fit_pass(
    p: np.ndarray, st: np.ndarray, ok: np.ndarray, line: np.ndarray, n_in: np.ndarray,
    n_try: int, need: int, cutoffs: tuple[float, ...], recentre: bool, s: Settings,
) -> tuple[bool, int, np.ndarray, np.ndarray, np.ndarray]:  # fmt: skip
    """A limb line from one pass's edges: (enough edges, kept, line, their points, strengths).

    It needs max(need, min_coverage x n_try) strong edges (`strong_edges`); `recentre` moves
    the line to their median offset first; then a Tukey fit per cut-off (x tukey_px), the line
    signed with `n_in` (2,) on its positive side.
    """
    keep = strong_edges(st, ok, s)
    n_keep = keep.sum()
    pts, strength = p[keep], st[keep]
    if n_keep < max(need, s.min_coverage * n_try):
        return False, n_keep, line, pts, strength
    if recentre:
        line = line.copy()
        line[2] -= np.median(pts[:, 0] * line[0] + pts[:, 1] * line[1] + line[2])
    for cut in cutoffs:
        line, _ = tukey_line(pts, cut * s.tukey_px, line, True, 4)
    if line[0] * n_in[0] + line[1] * n_in[1] < 0:
        line = -line
    return True, n_keep, line, pts, strength


@numba.njit(cache=True, nogil=True)
def refine_limb(
    im: Image, centres: np.ndarray, n_in: np.ndarray, line: np.ndarray, halves: np.ndarray,
    n_try: int, need: int, s: Settings,
) -> tuple[int, int, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:  # fmt: skip
    """Per-profile passes around a limb line, each followed by a Tukey line fit.

    Each pass (+- halves[i] px) centres the profiles through `centres` (N, 2) along `n_in`
    (2,, into the pipe) on the current `line` (3,, the pipe on its positive side; `_fit_pass`
    with `need` and `n_try`). Returns (outcome, the edges kept, the line, then `limb_stats`'
    points, ends and info).
    """
    normals = np.empty((centres.shape[0], 2))
    normals[:, 0], normals[:, 1] = n_in[0], n_in[1]
    step = s.sample_step_px
    pts, strength, n_keep = np.zeros((0, 2)), np.zeros(0), 0
    for half in halves:
        offsets = -(centres[:, 0] * line[0] + centres[:, 1] * line[1] + line[2])
        k = arange(-half - 2 * step, half + 2 * step + 1e-9, step)
        p, st, ok = edge_pass(im, centres, normals, offsets, k, s.min_chroma, True, s.rim_onset,
                              s.rim_reach_px)  # fmt: skip
        # (a rim move shifts the edges by more than the Tukey cut-off: recentred first)
        found, n_keep, line, pts, strength = _fit_pass(p, st, ok, line, n_in, n_try, need,
                                                       (1.0,), s.rim_onset > 0, s)  # fmt: skip
        if not found:
            return Outcome.FEW_EDGES, n_keep, line, np.zeros((0, 2)), np.zeros((2, 2)), np.zeros(3)
    code, inl, ends, info = limb_stats(pts, strength, line, s)
    return code, n_keep, line, inl, ends, info


@numba.njit(cache=True, nogil=True)
def track_limbs(
    im: Image, limbs: np.ndarray, oa: np.ndarray, probe: float, a: np.ndarray, k: np.ndarray,
    need: int, refine: bool, s: Settings,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:  # fmt: skip
    """Both limbs near their predicted lines, one band pass for both (`band_search`).

    `limbs` (2, 3) are the predicted lines (the pipe on their positive side), `oa` (6,) the
    predicted axis frame, `a` (A,) the stations along it, `probe` how far inside a limb a
    station's ROI test looks [px], `k` the band pass's sample offsets, `need` the fewest
    edge samples per limb, `refine` (a wide band) one more narrow pass per limb.

    Returns per limb the outcome (2,), counts (2, 2) (stations, edges kept), lines (2, 3),
    ends (2, 2, 2), info (2, 3) (inliers M, rms, median strength); the inliers of both
    (M0 + M1, 2).
    """
    o, t, m = oa[0:2], oa[2:4], oa[4:6]
    A = a.shape[0]
    status = np.zeros(2, np.int64)
    counts = np.zeros((2, 2), np.int64)
    lines, ends, info = np.zeros((2, 3)), np.zeros((2, 2, 2)), np.zeros((2, 3))
    rows = np.empty((2, A, 2))
    inner = np.empty((2 * A, 2))
    for j in range(2):
        ln = limbs[j]
        den = ln[0] * m[0] + ln[1] * m[1]
        lo_ = ln[0] * o[0] + ln[1] * o[1] + ln[2]
        lt = ln[0] * t[0] + ln[1] * t[1]
        for i in range(A):
            s_i = -(lo_ + a[i] * lt) / den
            for c in range(2):
                rows[j, i, c] = o[c] + a[i] * t[c] + s_i * m[c]
                inner[j * A + i, c] = rows[j, i, c] + probe * ln[c]
    keep = in_roi(im, inner)
    stations = [rows[0][keep[:A]], rows[1][keep[A:]]]
    n0, n1 = stations[0].shape[0], stations[1].shape[0]
    counts[0, 0], counts[1, 0] = n0, n1
    if n0 < need or n1 < need:
        status[0] = Outcome.FEW_STATIONS if n0 < need else Outcome.FOUND
        status[1] = Outcome.FEW_STATIONS if n1 < need else Outcome.FOUND
        return status, counts, lines, ends, info, np.zeros((0, 2))
    # one pass for both limbs; a row outside the image keeps the station smoothing apart
    C = np.full((n0 + n1 + 1, 2), -1e4)
    N = np.empty((n0 + n1 + 1, 2))
    C[:n0], C[n0 + 1 :] = stations[0], stations[1]
    N[: n0 + 1], N[n0 + 1 :] = limbs[0, :2], limbs[1, :2]
    p, st, ok = edge_pass(
        im, C, N, np.zeros(n0 + n1 + 1), k, s.min_chroma, True, s.rim_onset, s.rim_reach_px
    )
    pts_all = np.empty((0, 2))
    for j, (i0, i1) in enumerate(((0, n0), (n0 + 1, n0 + 1 + n1))):
        n_in, n_try = limbs[j, :2].copy(), i1 - i0
        # the median offset, then a wide and a narrow Tukey fit
        found, n_keep, fitted, pts, strength = _fit_pass(p[i0:i1], st[i0:i1], ok[i0:i1],
            limbs[j].copy(), n_in, n_try, need, (2.0, 1.0), True, s)  # fmt: skip
        code, inl, e, inf = Outcome.FEW_EDGES.value, np.zeros((0, 2)), np.zeros((2, 2)), np.zeros(3)
        if found and refine:  # a wide first band: one more narrow pass around the fit
            code, n_keep, fitted, inl, e, inf = refine_limb(
                im, stations[j], n_in, fitted, np.array([s.final_px]), n_try, s.min_points, s
            )
        elif found:
            code, inl, e, inf = limb_stats(pts, strength, fitted, s)
        status[j], counts[j, 1] = code, n_keep
        lines[j], ends[j], info[j] = fitted, e, inf
        pts_all = np.concatenate((pts_all, inl))
    return status, counts, lines, ends, info, pts_all
