"""Compiled terminal searches of the tracking mode (`terminals._terminal`, one call each).

`terminal_pass`: at a predicted terminal, one +- band pass along the axis around it.
`terminal_search`: at an end without a prediction (or where that pass found nothing), the
detection's search: the summed wide profiles' outermost strong material edge, then the
refine and final passes around it. Both first check the end region (inside the image, clear
of the arm), and fit the robust quadratic through each pass's edges
(`band_kernels.tukey_quadratic_ne`) and the tangent at its apex (`terminals._outline`).

`par` (13,) holds the settings, in this order: terminal_span, terminal_search_px,
terminal_search_width, border_px, arm_px, min_chroma, tukey_px, the least strength
(terminal_rel_gradient x the weaker limb's), inner_px, terminal_strong_fraction,
noise_factor, terminal_min_ratio, sample_step_px.

Status codes: 0 found; 1 narrower than 2 px; 2 at the border; 3 near the arm; 4 fewer than 5
edges on a pass; 5 fewer than 5 inliers; 6 too weak; 7 fewer than 5 wide profiles in view;
8 no outer edge on the summed profile.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from pipevision.vision.edges import kernels as kern
from pipevision.vision.edges.band_kernels import band_pass, mask_at, profiles, tukey_quadratic_ne


@numba.njit(cache=True, nogil=True)
def _profile_frames(
    o: np.ndarray, t: np.ndarray, m: np.ndarray, a_end: float, s: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Profile centres at `a_end` along the axis (o, t), offsets `s` along m; normals -t."""
    S = s.shape[0]
    centres = np.empty((S, 2))
    normals = np.empty((S, 2))
    for i in range(S):
        for c in range(2):
            centres[i, c] = o[c] + a_end * t[c] + s[i] * m[c]
            normals[i, c] = -t[c]
    return centres, normals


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
def _end_checks(
    shape: tuple[int, int], lens: np.ndarray, D: np.ndarray, arm: np.ndarray, has_arm: bool,
    scale: float, frame_oa: np.ndarray, mid_half: tuple[float, float], par: np.ndarray,
) -> int:  # fmt: skip
    """0, or 2 when the end region leaves the image, 3 when the arm mask is near it."""
    o, t, m, a_end = frame_oa[0:2], frame_oa[2:4], frame_oa[4:6], frame_oa[6]
    s_mid, half = mid_half
    search_px, search_w, border, arm_px = par[1], par[2], par[3], par[4]
    H, W = shape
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
        if not (border <= u <= W - 1 - border and border <= v <= H - 1 - border):
            return 2  # (a NaN point, from degenerate lines, is outside too)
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
        whole = np.array([0, 0, w, h], np.int64)  # the arm mask covers the image
        for i in range(uv2.shape[0]):
            if np.isnan(uv2[i, 0]) or np.isnan(uv2[i, 1]):
                return 3  # no pixel to test: as if the arm were there
            if mask_at(arm, whole, uv2[i, 0], uv2[i, 1], scale):
                return 3
    return 0


@numba.njit(cache=True, nogil=True)
def _outline(
    bgr: np.ndarray, gains: np.ndarray, lens: np.ndarray, D: np.ndarray, arm: np.ndarray,
    has_arm: bool, scale: float, frame_oa: np.ndarray, s: np.ndarray,
    mid_half: tuple[float, float], a_fit: np.ndarray, mean_abs: float, halves: np.ndarray,
    par: np.ndarray,
) -> tuple[int, np.ndarray, np.ndarray, np.ndarray]:  # fmt: skip
    """Passes around the outline estimate a_fit (S,), the robust quadratic, the apex tangent.

    `halves` are the passes' half-lengths [px]; `mean_abs` the background gradient the end
    must stand above (0: no such test). Returns status, line (3,), ends (2, 2) and
    (n_inliers, rms [px], strength).
    """
    o, t, m, a_end = frame_oa[0:2], frame_oa[2:4], frame_oa[4:6], frame_oa[6]
    s_mid, half = mid_half
    span, min_chroma, tukey, weakest, min_ratio, step = (
        par[0], par[5], par[6], par[7], par[11], par[12],
    )  # fmt: skip
    line = np.zeros(3)
    ends = np.zeros((2, 2))
    info = np.zeros(3)
    S = s.shape[0]
    centres, normals = _profile_frames(o, t, m, a_end, s)
    fit = a_fit.copy()
    coef = np.zeros(3)
    x, y, st, inl = np.zeros(0), np.zeros(0), np.zeros(0), np.zeros(0, np.bool_)
    for half_len in halves:
        k = _arange(-half_len - 2 * step, half_len + 2 * step + 1e-9, step)
        offsets = np.empty(S)
        for i in range(S):
            offsets[i] = -(fit[i] - a_end)  # along n_in = -t_out
        p, strength, ok = band_pass(bgr, gains, lens, D, centres, normals, offsets, k, arm,
                                    has_arm, scale, min_chroma, False)  # fmt: skip
        n_ok = 0
        for i in range(S):
            n_ok += ok[i]
        if n_ok < 5:
            return 4, line, ends, info
        x, y, st = np.empty(n_ok), np.empty(n_ok), np.empty(n_ok)
        q = 0
        for i in range(S):
            if ok[i]:
                x[q] = s[i] - s_mid
                y[q] = (p[i, 0] - o[0]) * t[0] + (p[i, 1] - o[1]) * t[1] - a_end
                st[q] = strength[i]
                q += 1
        coef, inl = tukey_quadratic_ne(x, y, tukey)
        if inl.sum() < 5:
            return 5, line, ends, info
        for i in range(S):
            xi = s[i] - s_mid
            fit[i] = a_end + ((coef[0] * xi + coef[1]) * xi + coef[2])
    n_in = inl.sum()
    st_in = np.empty(n_in)
    res2 = 0.0
    q = 0
    for i in range(x.shape[0]):
        if inl[i]:
            st_in[q] = st[i]
            r = y[i] - ((coef[0] * x[i] + coef[1]) * x[i] + coef[2])
            res2 += r * r
            q += 1
    st_med = np.median(st_in)
    if st_med < min_ratio * mean_abs or st_med < weakest:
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
def _stations(
    limbs: np.ndarray, frame_oa: np.ndarray, lin: np.ndarray, span: float
) -> tuple[np.ndarray, float, float]:
    """The stations across the pipe at the end (S,), its middle and half width there."""
    o, t, m, a_end = frame_oa[0:2], frame_oa[2:4], frame_oa[4:6], frame_oa[6]
    s_u = _across(limbs[0], o, t, m, a_end)
    s_l = _across(limbs[1], o, t, m, a_end)
    s_mid, half = 0.5 * (s_u + s_l), 0.5 * abs(s_u - s_l)
    s = np.empty(lin.shape[0])
    for i in range(lin.shape[0]):
        s[i] = s_mid + lin[i] * span * half
    return s, s_mid, half


@numba.njit(cache=True, nogil=True)
def _end_setup(
    bgr: np.ndarray, lens: np.ndarray, D: np.ndarray, arm: np.ndarray, has_arm: bool,
    scale: float, limbs: np.ndarray, frame_oa: np.ndarray, lin: np.ndarray, par: np.ndarray,
) -> tuple[int, np.ndarray, float, float]:  # fmt: skip
    """(status, stations, middle, half width) at an end: 1 too narrow, else `_end_checks`'."""
    s, s_mid, half = _stations(limbs, frame_oa, lin, par[0])
    if half < 1.0:
        return 1, s, s_mid, half
    shape = (bgr.shape[0], bgr.shape[1])
    code = _end_checks(shape, lens, D, arm, has_arm, scale, frame_oa, (s_mid, half), par)
    return code, s, s_mid, half


@numba.njit(cache=True, nogil=True)
def terminal_pass(
    bgr: np.ndarray, gains: np.ndarray, lens: np.ndarray, D: np.ndarray, arm: np.ndarray,
    has_arm: bool, scale: float, limbs: np.ndarray, frame_oa: np.ndarray, lin: np.ndarray,
    band_px: float, par: np.ndarray,
) -> tuple[int, np.ndarray, np.ndarray, np.ndarray]:  # fmt: skip
    """A predicted terminal (`terminals._terminal` with band_px): status, line, ends, info.

    `bgr` (H, W, 3) uint8 C-contiguous, `gains` (3,) float32, `lens` (4,) fx, fy, cx, cy and
    `D` the distortion, `arm` (h, w) bool at `scale` (`has_arm` False: none), `limbs` (2, 3)
    the upper and lower lines, `frame_oa` (7,) o, t_out (out of the pipe), m, a_end (the
    predicted apex along t_out), `lin` (S,) np.linspace(-1, 1, S), `par` the settings
    (module docstring).
    """
    code, s, s_mid, half = _end_setup(bgr, lens, D, arm, has_arm, scale, limbs, frame_oa, lin, par)
    if code:
        return code, np.zeros(3), np.zeros((2, 2)), np.zeros(3)
    a0 = np.full(s.shape[0], frame_oa[6])
    return _outline(bgr, gains, lens, D, arm, has_arm, scale, frame_oa, s, (s_mid, half), a0,
                    0.0, np.array([band_px]), par)  # fmt: skip


@numba.njit(cache=True, nogil=True)
def terminal_search(
    bgr: np.ndarray, gains: np.ndarray, lens: np.ndarray, D: np.ndarray, arm: np.ndarray,
    has_arm: bool, scale: float, limbs: np.ndarray, frame_oa: np.ndarray, lin: np.ndarray,
    halves: np.ndarray, par: np.ndarray,
) -> tuple[int, np.ndarray, np.ndarray, np.ndarray]:  # fmt: skip
    """The detection's search at an end (`terminals._terminal`): status, line, ends, info.

    As `terminal_pass`; a_end is the ROI's end, `halves` (refine_px, final_px).
    """
    code, s, s_mid, half = _end_setup(bgr, lens, D, arm, has_arm, scale, limbs, frame_oa, lin, par)
    if code:
        return code, np.zeros(3), np.zeros((2, 2)), np.zeros(3)
    o, t, m, a_end = frame_oa[0:2], frame_oa[2:4], frame_oa[4:6], frame_oa[6]
    search_px, search_w, inner_px, strong, noise, step = (
        par[1], par[2], par[8], par[9], par[10], par[12],
    )  # fmt: skip
    reach = max(search_px, search_w * 2.0 * half)
    # 1. the summed profiles' outermost strong material edge (a cap facing the camera has a
    # second, often stronger, edge inside: its rim)
    S = s.shape[0]
    centres, normals = _profile_frames(o, t, m, a_end, s)
    k = _arange(-reach - 2 * step, inner_px + 2 * step + 1e-9, step)
    vals, g, valid = profiles(bgr, gains, lens, D, centres, normals, np.zeros(S), k, arm,
                              has_arm, scale)  # fmt: skip
    n_valid = valid.sum()
    if n_valid < 5:
        return 7, np.zeros(3), np.zeros((2, 2)), np.zeros(3)
    G = np.zeros((1, g.shape[1]), np.float32)
    V = np.zeros((1, vals.shape[1], 3), np.float32)
    for i in range(S):  # row by row in float32, as numpy's mean over axis 0
        if valid[i]:
            for j in range(g.shape[1]):
                G[0, j] += g[i, j]
            for j in range(vals.shape[1]):
                for c in range(3):
                    V[0, j, c] += vals[i, j, c]
    nv = np.float32(n_valid)
    G /= nv
    V /= nv
    allowed = kern.material_mask(V, step, par[5])
    t0, _, ok0 = kern.pick_peaks(k[2 : k.shape[0] - 2], G, 2, strong, 4, noise, allowed, True)
    if not ok0[0]:
        return 8, np.zeros(3), np.zeros((2, 2)), np.zeros(3)
    mean_abs = np.median(G[0].astype(np.float64))  # the background the end must stand above
    a_fit = np.full(S, a_end - t0[0])
    return _outline(bgr, gains, lens, D, arm, has_arm, scale, frame_oa, s, (s_mid, half),
                    a_fit, mean_abs, halves, par)  # fmt: skip


@numba.njit(cache=True, nogil=True)
def find_terminals(
    bgr: np.ndarray, gains: np.ndarray, lens: np.ndarray, D: np.ndarray, arm: np.ndarray,
    has_arm: bool, scale: float, limbs: np.ndarray, limb_ends: np.ndarray, R: np.ndarray,
    predicted: np.ndarray, lin: np.ndarray, band_px: float, halves: np.ndarray,
    par: np.ndarray,
) -> tuple[int, np.ndarray, np.ndarray, np.ndarray]:  # fmt: skip
    """`terminals.find_terminals` of a tracked image: (count, lines (2, 3), ends, info (2, 3)).

    `limb_ends` (4, 2) are the upper and lower limbs' endpoints, `R` (N, 2) the ROI points,
    `predicted` (P, 3) the predicted terminal lines; the rest as `terminal_search`.
    """
    lines = np.zeros((2, 3))
    ends = np.zeros((2, 2, 2))
    info = np.zeros((2, 3))
    mid = limbs[0] - limbs[1]  # the bisector between the limbs
    mid = mid / math.hypot(mid[0], mid[1])
    t = np.array([mid[1], -mid[0]])
    t /= math.sqrt(t[0] * t[0] + t[1] * t[1])
    if t[0] < 0 or (t[0] == 0 and t[1] < 0):
        t = -t
    m = np.array([-t[1], t[0]])
    c = np.zeros(2)
    for i in range(4):
        c += limb_ends[i]
    c /= 4.0
    off = mid[0] * c[0] + mid[1] * c[1] + mid[2]
    o = np.array([c[0] - off * mid[0], c[1] - off * mid[1]])  # on the bisector
    half_w = 0.5 * abs(_across(limbs[0], o, t, m, 0.0) - _across(limbs[1], o, t, m, 0.0))
    # the ROI's extent between the limbs, when an end has no prediction or none was found
    n_in, a_lo, a_hi = -1, np.inf, -np.inf
    n_pred = predicted.shape[0]
    count = 0
    for k in range(2):
        sign = -1.0 if k == 0 else 1.0
        oa = np.array([o[0], o[1], sign * t[0], sign * t[1], m[0], m[1], 0.0])
        status = -1
        for q in range(n_pred):  # a predicted terminal of this end faces into the pipe
            ln = predicted[q]
            along = ln[0] * oa[2] + ln[1] * oa[3]
            if along < -0.5:
                oa[6] = -(ln[0] * o[0] + ln[1] * o[1] + ln[2]) / along
                status, line, e, inf = terminal_pass(bgr, gains, lens, D, arm, has_arm, scale,
                                                     limbs, oa, lin, band_px, par)  # fmt: skip
                break
        if status != 0:  # no prediction, or not found near it: the detection's search
            if n_in < 0:
                n_in = 0
                for i in range(R.shape[0]):
                    dx, dy = R[i, 0] - o[0], R[i, 1] - o[1]
                    if abs(dx * m[0] + dy * m[1]) < 0.8 * half_w:
                        a = dx * t[0] + dy * t[1]
                        n_in += 1
                        a_lo, a_hi = min(a_lo, a), max(a_hi, a)
            if n_in < 3:
                continue
            oa[6] = a_lo * sign if k == 0 else a_hi * sign
            status, line, e, inf = terminal_search(bgr, gains, lens, D, arm, has_arm, scale,
                                                   limbs, oa, lin, halves, par)  # fmt: skip
        if status == 0:
            lines[count], ends[count], info[count] = line, e, inf
            count += 1
    return count, lines, ends, info
