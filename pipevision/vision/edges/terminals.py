"""Terminals: the pipe's end-cap outline at each end in view, as the tangent at its apex.

At each end of the pipe that is neither at the image border nor next to the arm, profiles
along the axis at `terminal_stations` stations across the width find the end cap's outline:
first their sum (the outermost strong material edge: when the cap faces the camera, the rim
between the cap face and the body is a second edge inside it), then per profile, around it, in
two narrow passes. A robust quadratic through the sub-pixel edges gives the outline's
outermost point and the tangent there; its plane K^T l is tangent to the end cap rim
(`pipevision.vision.pose.true_lines`).
"""

from __future__ import annotations

import numpy as np

from pipevision.vision.edges import kernels as kern
from pipevision.vision.edges.line_geometry import canonical_axis_direction
from pipevision.vision.edges.profiles import (
    SearchFrame,
    distort_px,
    gradient_profiles,
    material_edges,
    median,
    pick_peaks,
    profile_edges,
)
from pipevision.vision.edges.types import EdgeConfig, Line2D


def find_terminals(
    frame: SearchFrame,
    upper: Line2D,
    lower: Line2D,
    R: np.ndarray,
    cfg: EdgeConfig,
    predicted: tuple[np.ndarray, ...] = (),
    band_px: float = 6.0,
) -> list[Line2D]:
    """Terminal lines at the ends of the pipe that are neither cut by the border nor the arm.

    `R` (N, 2) are undistorted full-resolution pixels of the ROI: the ends searched are the
    extreme ones of those between the limbs. At an end with a `predicted` terminal line (3,)
    (tracking), narrow passes around the prediction are made first (+- `band_px`); the
    detection's search runs at that end when they find nothing.
    Returns 0, 1 or 2 lines, in no particular order.
    """
    mid = upper.line - lower.line  # the bisector between the limbs
    mid = mid / np.hypot(mid[0], mid[1])
    t = canonical_axis_direction(np.array([mid[1], -mid[0]]))
    m = np.array([-t[1], t[0]])
    c = np.vstack([upper.endpoints, lower.endpoints]).mean(axis=0)
    o = c - (mid @ np.append(c, 1.0)) * mid[:2]  # on the bisector
    s_u = _across(upper.line, o, t, m, 0.0)
    s_l = _across(lower.line, o, t, m, 0.0)
    half_w = 0.5 * abs(s_u - s_l)
    ends: list[tuple[float, float]] = []  # the ROI's extent between the limbs (when needed)

    def roi_ends() -> list[tuple[float, float]]:
        if not ends:
            D = R - o
            a_r, s_r = D @ t, D @ m
            inside = np.abs(s_r) < 0.8 * half_w
            a_in = a_r[inside]
            if len(a_in) >= 3:
                ends.extend([(-1.0, float(a_in.min())), (1.0, float(a_in.max()))])
            else:
                ends.append((0.0, 0.0))  # too few ROI pixels between the limbs: no terminal
        return ends

    if not predicted and len(roi_ends()) < 2:
        return []
    out = []
    for k, sign in enumerate((-1.0, 1.0)):
        t_out = sign * t
        # a predicted terminal of this end faces into the pipe: its normal is along -t_out
        pred = [ln for ln in predicted if float(np.asarray(ln)[:2] @ t_out) < -0.5]
        term = None
        if pred:
            a_pred = -(pred[0][:2] @ o + pred[0][2]) / float(pred[0][:2] @ t_out)
            term = _terminal(frame, upper, lower, o, t_out, m, float(a_pred), cfg, band_px)
        if term is None:  # no prediction, or not found near it: the detection's search
            found = roi_ends()
            if len(found) < 2:
                continue
            term = _terminal(frame, upper, lower, o, t_out, m, found[k][1] * sign, cfg)
        if term is not None:
            out.append(term)
    return out


def _across(line: np.ndarray, o: np.ndarray, t: np.ndarray, m: np.ndarray, a: float) -> float:
    """S where the line crosses o + a t + s m."""
    p = o + a * t
    return float(-(line[:2] @ p + line[2]) / (line[:2] @ m))


def _terminal(
    frame: SearchFrame,
    upper: Line2D,
    lower: Line2D,
    o: np.ndarray,
    t_out: np.ndarray,
    m: np.ndarray,
    a_end: float,
    cfg: EdgeConfig,
    band_px: float | None = None,
) -> Line2D | None:
    """The terminal at o + a_end t_out (t_out points out of the pipe), or None.

    With `band_px` (tracking), a_end is the predicted outline apex: the wide search is
    skipped and the first per-profile pass spans +- band_px around it.
    """
    s_u = _across(upper.line, o, t_out, m, a_end)
    s_l = _across(lower.line, o, t_out, m, a_end)
    s_mid, half = 0.5 * (s_u + s_l), 0.5 * abs(s_u - s_l)
    if half < 1.0:
        return None
    s = s_mid + np.linspace(-1.0, 1.0, cfg.terminal_stations) * cfg.terminal_span * half
    centres = o + a_end * t_out + s[:, None] * m
    # the end region, out to the search range and across the full width, must be in view
    reach = max(cfg.terminal_search_px, cfg.terminal_search_width * 2.0 * half)
    along = np.array([-2.0 * half, 0.0, reach + cfg.border_px])
    across = s_mid + np.array([-1.0, 0.0, 1.0]) * (half + cfg.border_px)
    grid = o + (a_end + along)[:, None, None] * t_out + across[None, :, None] * m
    uv = distort_px(frame.camera, grid.reshape(-1, 2))
    H, W = frame.bgr.shape[:2]
    b = cfg.border_px
    if np.any((uv < b) | (uv > np.array([W - 1 - b, H - 1 - b]))):
        return None
    if frame.arm is not None:
        along = np.arange(-2.0 * half, reach + cfg.arm_px, 2.0)
        across = s_mid + np.arange(-half - cfg.arm_px, half + cfg.arm_px + 1e-9, 2.0)
        grid = o + (a_end + along)[:, None, None] * t_out + across[None, :, None] * m
        if frame.lookup(frame.arm, distort_px(frame.camera, grid.reshape(-1, 2))).any():
            return None
    n_in = -t_out
    if band_px is not None:
        a0 = np.full(len(s), a_end)
        return _outline(frame, upper, lower, o, t_out, m, s, (s_mid, half), a_end, a0, 0.0,
                        (band_px,), cfg)  # fmt: skip
    # 1. the summed profiles of the stations find the outer outline: when the cap faces the
    # camera, the rim between the cap face and the body is a second (often stronger) edge
    # inside it; the outline is the outermost strong peak of the sum.
    wide = (-reach, cfg.inner_px)
    k, g, valid, vals = gradient_profiles(frame, centres, n_in, wide, cfg.sample_step_px)
    if valid.sum() < 5:
        return None
    G = g[valid].mean(axis=0, keepdims=True)
    allowed = material_edges(
        vals[valid].mean(axis=0, keepdims=True), cfg.sample_step_px, cfg.min_chroma
    )
    t0, g0, ok0 = pick_peaks(
        k, G, "outer", cfg.terminal_strong_fraction, 4, cfg.noise_factor, allowed
    )
    if not ok0[0]:
        return None
    mean_abs = float(median(G))  # the background level the end must stand above
    a_fit = np.full(len(s), a_end - float(t0[0]))
    return _outline(frame, upper, lower, o, t_out, m, s, (s_mid, half), a_end, a_fit, mean_abs,
                    (cfg.refine_px, cfg.final_px), cfg)  # fmt: skip


def _outline(
    frame: SearchFrame,
    upper: Line2D,
    lower: Line2D,
    o: np.ndarray,
    t_out: np.ndarray,
    m: np.ndarray,
    s: np.ndarray,
    mid_half: tuple[float, float],
    a_end: float,
    a_fit: np.ndarray,
    mean_abs: float,
    halves_px: tuple[float, ...],
    cfg: EdgeConfig,
) -> Line2D | None:
    """Per-profile passes around the outline estimate a_fit (S,), a robust quadratic, its apex.

    `s` (S,) are the stations across the pipe, `mid_half` its middle and half width there;
    `mean_abs` is the background gradient the end must stand above (0: no such test).
    """
    n_in = -t_out
    s_mid, half = mid_half
    centres = o + a_end * t_out + s[:, None] * m
    # 2. per profile, around it: a robust quadratic through the sub-pixel edges
    for half_len in halves_px:
        offsets = -(a_fit - a_end)  # along n_in = -t_out
        p, strength, ok = profile_edges(frame, centres, n_in, (-half_len, half_len), cfg, offsets)
        if ok.sum() < 5:
            return None
        a_i = (p - o) @ t_out - a_end
        coef, inl = _fit_quadratic(s[ok] - s_mid, a_i[ok], cfg.tukey_px)
        if inl.sum() < 5:
            return None
        a_fit = a_end + _quadratic(coef, s - s_mid)
    st = float(median(strength[ok][inl]))
    if st < cfg.terminal_min_ratio * mean_abs or st < cfg.terminal_rel_gradient * min(
        upper.contrast, lower.contrast
    ):
        return None
    c2, c1, c0 = coef
    lim = cfg.terminal_span * half
    s_star = -c1 / (2.0 * c2) if abs(c2) > 1e-9 else 0.0
    s_star = float(np.clip(s_star, -lim, lim))
    slope = c1 + 2.0 * c2 * s_star
    a_star = float(_quadratic(coef, s_star))
    P = o + (a_end + a_star) * t_out + (s_mid + s_star) * m
    d = m + slope * t_out
    d = d / np.linalg.norm(d)
    nrm = np.array([-d[1], d[0]])
    if nrm @ n_in < 0:
        nrm = -nrm
    line = np.array([nrm[0], nrm[1], -nrm @ P])
    res = a_i[ok][inl] - _quadratic(coef, s[ok][inl] - s_mid)
    ends = np.array([P - lim * d, P + lim * d])
    rms = float(np.sqrt(np.mean(res**2)))
    return Line2D(line, ends, int(inl.sum()), rms, st)


def _quadratic(coef: np.ndarray, x: np.ndarray | float) -> np.ndarray:
    """c2 x^2 + c1 x + c0 as `np.polyval` evaluates it (Horner), without its overhead."""
    return (coef[0] * x + coef[1]) * x + coef[2]


def _fit_quadratic(x: np.ndarray, y: np.ndarray, tukey: float) -> tuple[np.ndarray, np.ndarray]:
    """Tukey-weighted least-squares y = c2 x^2 + c1 x + c0; (coefficients, inliers)."""
    x = np.ascontiguousarray(x, dtype=float)
    return kern.tukey_quadratic(x, np.ascontiguousarray(y, dtype=float), float(tukey))
