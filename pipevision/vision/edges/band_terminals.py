"""Compiled terminal searches, of the detection and the tracking (`find_terminals`).

At each end of the pipe that is neither at the image border nor next to the arm, profiles
along the axis at `terminal_stations` stations across the width find the end cap's outline:
at a predicted terminal (tracking), one +- band pass around it; at an end without one (or
where that pass found nothing), the summed wide profiles' outermost strong material edge
(when the cap faces the camera, the rim between the cap face and the body is a second, often
stronger, edge inside it), then the refine and final passes around it. A robust quadratic
through each pass's edges (`band_fits.tukey_quadratic`), and the tangent at its apex: a line
whose plane K^T l is tangent to the end cap rim (`pipevision.sim.true_lines`). Outcomes are
`band_kernels.Outcome` values.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from pipevision.vision.edges.band_fits import tukey_quadratic
from pipevision.vision.edges.band_kernels import (
    Image,
    Outcome,
    Settings,
    arange,
    axis_frame,
    distort,
    extent_across,
    mask_at,
)
from pipevision.vision.edges.kernels import OUTER, edge_pass, material_mask, pick_peaks, profiles


@numba.njit(cache=True, nogil=True)
def _across(line: np.ndarray, o: np.ndarray, t: np.ndarray, m: np.ndarray, a: float) -> float:
    """S where the line crosses o + a t + s m."""
    px, py = o[0] + a * t[0], o[1] + a * t[1]
    return -(line[0] * px + line[1] * py + line[2]) / (line[0] * m[0] + line[1] * m[1])


@numba.njit(cache=True, nogil=True)
def _grid(oa: np.ndarray, along: np.ndarray, across: np.ndarray) -> np.ndarray:
    """(A x C, 2) points o + (a_end + along[i]) t_out + across[j] m, row by row."""
    out = np.empty((along.shape[0] * across.shape[0], 2))
    for i in range(along.shape[0]):
        for j in range(across.shape[0]):
            for c in range(2):  # (scalars: no temporary arrays in the loop)
                out[i * across.shape[0] + j, c] = (
                    oa[c] + (oa[6] + along[i]) * oa[2 + c] + across[j] * oa[4 + c]
                )
    return out


@numba.njit(cache=True, nogil=True)
def _end_checks(im: Image, oa: np.ndarray, s_mid: float, half: float, s: Settings) -> int:
    """FOUND, AT_BORDER when the end region leaves the image, NEAR_ARM when the arm is near.

    `oa` (7,) is o, t_out (out of the pipe), m and a_end, the end's position along t_out.
    """
    H, W = im.bgr.shape[0], im.bgr.shape[1]
    border = s.border_px
    reach = max(s.terminal_search_px, s.terminal_search_width * 2.0 * half)
    along = np.array([-2.0 * half, 0.0, reach + border])
    uv = distort(im.lens, _grid(oa, along, s_mid + np.array([-1.0, 0.0, 1.0]) * (half + border)))
    for i in range(9):
        u, v = uv[i, 0], uv[i, 1]
        if not (border <= u <= W - 1 - border and border <= v <= H - 1 - border):
            return Outcome.AT_BORDER  # (a NaN point, from degenerate lines, is outside too)
    if im.has_arm:
        arm, scale = im.arm, im.scale  # (out of the loop: no reference counting)
        h, w = arm.shape
        al = arange(-2.0 * half, reach + s.arm_px, 2.0)
        ac = s_mid + arange(-half - s.arm_px, half + s.arm_px + 1e-9, 2.0)
        uv2 = distort(im.lens, _grid(oa, al, ac))
        whole = np.array([0, 0, w, h], np.int64)  # the arm mask covers the image
        for i in range(uv2.shape[0]):
            if np.isnan(uv2[i, 0]) or np.isnan(uv2[i, 1]):
                return Outcome.NEAR_ARM  # no pixel to test: as if the arm were there
            if mask_at(arm, whole, uv2[i, 0], uv2[i, 1], scale):
                return Outcome.NEAR_ARM
    return Outcome.FOUND


@numba.njit(cache=True, nogil=True)
def _outline(
    im: Image, oa: np.ndarray, st_s: np.ndarray, centres: np.ndarray, normals: np.ndarray,
    s_mid: float, half: float, a_fit: np.ndarray, mean_abs: float, halves: np.ndarray,
    weakest: float, s: Settings,
) -> tuple[int, np.ndarray, np.ndarray, np.ndarray]:  # fmt: skip
    """Passes around the outline estimate a_fit (S,), the robust quadratic, the apex tangent.

    `st_s` (S,) are the stations across the pipe (`centres` (S, 2) at the end, their
    profiles along `normals`, -t_out), `s_mid` and `half` its middle and half
    width there; `halves` the passes' half-lengths [px]; `mean_abs` the background gradient
    the end must stand above (0: no such test), `weakest` the least strength. Returns the
    outcome, the line (3,), its ends (2, 2) and (n_inliers, rms [px], strength).
    """
    o, t, m, a_end = oa[0:2], oa[2:4], oa[4:6], oa[6]
    line, ends, info = np.zeros(3), np.zeros((2, 2)), np.zeros(3)
    fit = a_fit.copy()
    step = s.sample_step_px
    coef = np.zeros(3)
    x, y, st, inl = np.zeros(0), np.zeros(0), np.zeros(0), np.zeros(0, np.bool_)
    for half_len in halves:
        k = arange(-half_len - 2 * step, half_len + 2 * step + 1e-9, step)
        offsets = -(fit - a_end)  # along n_in = -t_out
        p, strength, ok = edge_pass(im, centres, normals, offsets, k, s.min_chroma, False)
        if ok.sum() < 5:
            return Outcome.FEW_PASS_EDGES, line, ends, info
        x = st_s[ok] - s_mid
        y = (p[ok, 0] - o[0]) * t[0] + (p[ok, 1] - o[1]) * t[1] - a_end
        st = strength[ok]
        coef, inl = tukey_quadratic(x, y, s.tukey_px)
        if inl.sum() < 5:
            return Outcome.FEW_INLIERS, line, ends, info
        xs = st_s - s_mid
        fit = a_end + ((coef[0] * xs + coef[1]) * xs + coef[2])
    n_in = inl.sum()
    res = y[inl] - ((coef[0] * x[inl] + coef[1]) * x[inl] + coef[2])
    st_med = np.median(st[inl])
    if st_med < s.terminal_min_ratio * mean_abs or st_med < weakest:
        return Outcome.WEAK, line, ends, info
    # the outline's apex (clipped to the stations' span) and the tangent there
    c2, c1 = coef[0], coef[1]
    lim = s.terminal_span * half
    s_star = -c1 / (2.0 * c2) if abs(c2) > 1e-9 else 0.0
    s_star = min(max(s_star, -lim), lim)
    slope = c1 + 2.0 * c2 * s_star
    a_star = (c2 * s_star + c1) * s_star + coef[2]
    P = o + (a_end + a_star) * t + (s_mid + s_star) * m
    d = m + slope * t
    d /= math.sqrt(d[0] ** 2 + d[1] ** 2)
    nx, ny = -d[1], d[0]
    if -(nx * t[0] + ny * t[1]) < 0:  # the normal points into the pipe (along -t_out)
        nx, ny = -nx, -ny
    line[0], line[1], line[2] = nx, ny, -(nx * P[0] + ny * P[1])
    ends[0], ends[1] = P - lim * d, P + lim * d
    info[0], info[1], info[2] = n_in, math.sqrt(np.sum(res * res) / n_in), st_med
    return Outcome.FOUND, line, ends, info


@numba.njit(cache=True, nogil=True)
def _end(
    im: Image, limbs: np.ndarray, oa: np.ndarray, lin: np.ndarray, band_px: float,
    weakest: float, s: Settings,
) -> tuple[int, np.ndarray, np.ndarray, np.ndarray]:  # fmt: skip
    """The terminal at one end: outcome, line (3,), ends (2, 2), info (as `_outline`).

    `limbs` (2, 3) are the upper and lower lines, `oa` (7,) o, t_out, m and a_end, `lin` (S,)
    np.linspace(-1, 1, S) places the stations across the width. With `band_px` > 0, a_end is a
    predicted outline apex (tracking): one +- band_px pass around it. Else a_end is the ROI's
    end: the summed wide profiles' outermost strong material edge, then the refine and final
    passes around it. Either first checks the end region (`_end_checks`).
    """
    o, t, m, a_end = oa[0:2], oa[2:4], oa[4:6], oa[6]
    s_u = _across(limbs[0], o, t, m, a_end)
    s_l = _across(limbs[1], o, t, m, a_end)
    s_mid, half = 0.5 * (s_u + s_l), 0.5 * abs(s_u - s_l)
    st_s = s_mid + lin * s.terminal_span * half
    code = Outcome.NARROW if half < 1.0 else _end_checks(im, oa, s_mid, half, s)
    if code != Outcome.FOUND:
        return code, np.zeros(3), np.zeros((2, 2)), np.zeros(3)
    S = st_s.shape[0]
    centres, normals = np.empty((S, 2)), np.empty((S, 2))
    for i in range(S):  # the stations at the end, their profiles along -t_out
        for c in range(2):
            centres[i, c], normals[i, c] = o[c] + a_end * t[c] + st_s[i] * m[c], -t[c]
    at = (st_s, centres, normals, s_mid, half)
    if band_px > 0:
        return _outline(im, oa, *at, np.full(S, a_end), 0.0, np.array([band_px]), weakest, s)
    step = s.sample_step_px
    reach = max(s.terminal_search_px, s.terminal_search_width * 2.0 * half)
    k = arange(-reach - 2 * step, s.inner_px + 2 * step + 1e-9, step)
    vals, g, valid = profiles(im, centres, normals, np.zeros(S), k)
    n_valid = valid.sum()
    if n_valid < 5:
        return Outcome.FEW_PROFILES, np.zeros(3), np.zeros((2, 2)), np.zeros(3)
    G = np.zeros((1, g.shape[1]), np.float32)
    V = np.zeros((1, vals.shape[1], 3), np.float32)
    for q in np.flatnonzero(valid):  # row by row in float32, as numpy's mean over axis 0
        G[0] += g[q]
        V[0] += vals[q]
    nv = np.float32(n_valid)
    G /= nv
    V /= nv
    allowed = material_mask(V, step, s.min_chroma)
    strong, noise = s.terminal_strong_fraction, s.noise_factor
    t0, _, ok0 = pick_peaks(k[2 : k.shape[0] - 2], G, OUTER, strong, 4, noise, allowed, True)
    if not ok0[0]:
        return Outcome.NO_OUTER_EDGE, np.zeros(3), np.zeros((2, 2)), np.zeros(3)
    mean_abs = np.median(G[0].astype(np.float64))  # the background the end must stand above
    a_fit = np.full(S, a_end - t0[0])
    halves = np.array([s.refine_px, s.final_px])
    return _outline(im, oa, *at, a_fit, mean_abs, halves, weakest, s)


@numba.njit(cache=True, nogil=True)
def find_terminals(
    im: Image, limbs: np.ndarray, limb_ends: np.ndarray, R: np.ndarray, predicted: np.ndarray,
    lin: np.ndarray, band_px: float, weakest: float, s: Settings,
) -> tuple[int, np.ndarray, np.ndarray, np.ndarray]:  # fmt: skip
    """The terminals at both ends: (count, lines (2, 3), ends (2, 2, 2), info (2, 3)).

    `limbs` (2, 3) are the upper and lower lines, `limb_ends` (4, 2) their endpoints, `R`
    (N, 2) the ROI points (the ends searched are the extreme ones of those between the
    limbs), `predicted` (P, 3) predicted terminal lines (tracking): at an end with one, a
    +- `band_px` pass around it first; the search from the ROI's extent where it finds
    nothing. `lin` (S,) places the stations across the width, `weakest` is the least
    strength of an end.
    """
    lines, ends, info = np.zeros((2, 3)), np.zeros((2, 2, 2)), np.zeros((2, 3))
    _, frame, ext = axis_frame(limbs, limb_ends)
    o, t, m = frame[0:2], frame[2:4], frame[4:6]
    half_w = 0.5 * abs(ext[0] - ext[1])
    # the ROI's extent between the limbs, when an end has no prediction or none was found
    n_in, a_lo, a_hi = -1, np.inf, -np.inf
    count = 0
    for k in range(2):
        sign = -1.0 if k == 0 else 1.0
        oa = np.array([o[0], o[1], sign * t[0], sign * t[1], m[0], m[1], 0.0])
        status = -1
        for q in range(predicted.shape[0]):  # a predicted terminal of this end faces inwards
            ln = predicted[q]
            along = ln[0] * oa[2] + ln[1] * oa[3]
            if along < -0.5:
                oa[6] = -(ln[0] * o[0] + ln[1] * o[1] + ln[2]) / along
                status, line, e, inf = _end(im, limbs, oa, lin, band_px, weakest, s)
                break
        if status != Outcome.FOUND:  # no prediction, or not found near it: the search
            if n_in < 0:
                n_in, a_lo, a_hi = extent_across(R, frame, -0.8 * half_w, 0.8 * half_w)
            if n_in < 3:
                continue
            oa[6] = a_lo * sign if k == 0 else a_hi * sign
            status, line, e, inf = _end(im, limbs, oa, lin, 0.0, weakest, s)
        if status == Outcome.FOUND:
            lines[count], ends[count], info[count] = line, e, inf
            count += 1
    return count, lines, ends, info
