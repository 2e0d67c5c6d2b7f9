"""Pipe contour lines in one image: the two long edges (limbs) and the terminal, sub-pixel.

Lines live in the UNDISTORTED pixel frame of the camera's K: a line l = (a, b, c), with
a^2 + b^2 = 1, holds the undistorted pixels x = K @ (x_n, y_n, 1) of the normalised points
(x_n, y_n) on it, l @ x = 0; the plane through the camera centre that projects onto it is K^T l
(`pipevision.camera.back_project_line(l, K @ [I | 0])`). Only there is a cylinder's limb a
straight line. Every line is signed so that the pipe lies on its positive side.

Method (per candidate ROI blob, best first):

1. Coarse: the blob's pixels (ROI resolution, looked up in a cached undistortion table) give
   the pipe's direction (principal axis); the blob hull's points on each side, away from the
   ends, give a coarse line per limb (Huber fit).
2. Fine, at full resolution: profiles across each coarse line every `station_step_px`, kept
   where the ROI is on their inner side and the arm mask (with margin) does not touch them,
   are sampled from the raw image through the lens distortion (cv2.remap) and projected onto
   the colour direction (pipe mean - background mean) of that very line, so a yellow-on-blue
   step is strong while grout lines (grey on cyan) and shadows (darker cyan) are weak. The
   edge on each profile is the sub-pixel (parabola) maximum of the derivative rising into the
   pipe. A Tukey-weighted total least-squares line through the edge points, then a second,
   narrower pass around it, gives the limb.
3. Terminal: at each end of the pipe that is neither at the image border nor next to the arm,
   profiles along the axis at stations across the width find the end cap's outline; a robust
   quadratic through them gives its outermost point and the tangent there.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import cv2
import numpy as np
from scipy.ndimage import maximum_filter1d

from pipevision.camera import CameraModel
from pipevision.limbs import canonical_axis_direction, split_upper_lower


@dataclass(frozen=True)
class Line2D:
    """One fitted image line, undistorted pixel frame of the camera's K (module docstring)."""

    line: np.ndarray  # (3,) (a, b, c), a^2 + b^2 = 1, the pipe on the positive side
    endpoints: np.ndarray  # (2, 2) extent of the supporting edge points on the line [px]
    n_points: int  # edge points the fit kept
    rms_px: float  # RMS distance of the kept points from the line [px]
    contrast: float  # median edge strength (colour-projected gradient) [grey level / px]


@dataclass(frozen=True)
class PipeLines:
    """The pipe's contour lines in one image (see the module docstring for the frame).

    `upper` and `lower` are the two limbs: with the pipe's image direction taken left to
    right, `upper` is the limb with the smaller v (for a vertical pipe, the right-hand one;
    `pipevision.limbs.split_upper_lower`). `terminals` are tangents of the end cap outlines at
    their outermost points (none, one or both ends), strongest first; their planes K^T l are
    tangent to the end cap rims (`pipevision.limbs`).
    """

    upper: Line2D
    lower: Line2D
    terminals: tuple[Line2D, ...]
    width_px: float  # distance between the limbs at the middle of the seen pipe [px]

    @property
    def terminal(self) -> Line2D | None:
        """The strongest terminal line, or None when no end is seen."""
        return self.terminals[0] if self.terminals else None


@dataclass(frozen=True)
class EdgeConfig:
    """Profile search and fit settings; lengths in full-resolution pixels."""

    station_step_px: float = 4.0  # spacing of the profiles along a line
    search_px: float = 10.0  # first pass: profile length outside the coarse edge, at least
    search_width: float = 0.4  # ... or this many pipe widths (a dark underside is not in the ROI)
    inner_px: float = 6.0  # first pass: profile length inside the coarse edge
    strong_fraction: float = 0.5  # a limb edge is the innermost peak this strong (of the max)
    noise_factor: float = 1.5  # ... and this many times the profile's median gradient
    min_chroma: float = 0.03  # chromaticity change of a material edge (not shadow, not grout)
    refine_px: float = 3.0  # second pass: half-length around the first fit
    final_px: float = 2.0  # third pass: half-length around the second fit
    segment_agree_px: float = 2.0  # first-pass segments within this of their median offset
    sample_step_px: float = 0.5  # sampling step along a profile
    end_trim: float = 0.5  # drop limb stations within this many pipe widths of an end
    min_gradient: float = 2.0  # weakest accepted edge [grey level / px]
    rel_gradient: float = 0.35  # and at least this fraction of the line's median edge
    tukey_px: float = 1.5  # Tukey biweight cut-off of the robust fits [px]
    min_points: int = 12  # fewest edge points a limb needs
    min_coverage: float = 0.3  # fewest edge points as a fraction of the profiles tried
    max_pair_angle_deg: float = 12.0  # limbs must be this close to parallel
    min_width_px: float = 4.0  # narrowest pipe image
    min_elongation: float = 1.5  # a blob's principal axes ratio, below which it is no pipe
    terminal_search_px: float = 14.0  # profile length outside the ROI's end, at least
    terminal_search_width: float = 0.8  # ... or this many pipe widths
    terminal_strong_fraction: float = 0.3  # the end is the outermost peak this strong
    terminal_stations: int = 13  # profiles across the width at an end
    terminal_span: float = 0.45  # fraction of the width they cover (the cap outline curves)
    terminal_min_ratio: float = 2.5  # end edge / median gradient along its profiles (MARIS)
    terminal_rel_gradient: float = 0.3  # end edge / limb edge strength
    border_px: float = 4.0  # an end this close to the image border is cut by it
    arm_px: float = 6.0  # an end this close to the arm mask may be hidden by it


@dataclass(frozen=True)
class EdgeResult:
    """The lines of one image, or why there are none."""

    lines: PipeLines | None
    reason: str | None  # None when found
    blob_index: int  # which ROI blob gave the lines (-1: none)


@lru_cache(maxsize=8)
def undistortion_table(camera: CameraModel, scale: float) -> np.ndarray:
    """(h, w, 2) float32 undistorted full-resolution pixels of each pixel of a scaled image.

    `camera` is the full-resolution model; the table is for its images resized by `scale`.
    """
    rays = camera.scaled(scale).pixel_rays()
    K = camera.K
    uv = np.empty(rays.shape[:2] + (2,), np.float32)
    uv[..., 0] = K[0, 0] * rays[..., 0] + K[0, 2]
    uv[..., 1] = K[1, 1] * rays[..., 1] + K[1, 2]
    uv.setflags(write=False)
    return uv


def distort_px(camera: CameraModel, xu: np.ndarray) -> np.ndarray:
    """(..., 2) distorted pixels of (..., 2) undistorted pixels (K frame)."""
    shape = xu.shape
    xu = xu.reshape(-1, 2)
    xy = np.column_stack([(xu[:, 0] - camera.cx) / camera.fx, (xu[:, 1] - camera.cy) / camera.fy])
    d = camera.distort(xy)
    out = np.column_stack([camera.fx * d[:, 0] + camera.cx, camera.fy * d[:, 1] + camera.cy])
    return out.reshape(shape)


@dataclass(frozen=True)
class _Frame:
    """An image of the pipe being searched: raw image, its camera, ROI and arm lookups."""

    bgr: np.ndarray  # (H, W, 3) uint8 raw full resolution
    gains: np.ndarray  # (3,) grey-world gains
    camera: CameraModel  # full resolution
    scale: float  # ROI resolution / full resolution
    roi: np.ndarray  # (h, w) bool ROI mask (all blobs)
    arm: np.ndarray | None  # (h, w) bool arm mask at ROI resolution
    arm_near: np.ndarray | None = None  # (h, w) bool the arm mask dilated by 2 ROI px

    def lookup(self, mask: np.ndarray, uv_d: np.ndarray) -> np.ndarray:
        """Mask at the ROI pixels nearest to full-resolution distorted pixels (..., 2)."""
        h, w = mask.shape
        u = np.clip(np.rint((uv_d[..., 0] + 0.5) * self.scale - 0.5), 0, w - 1).astype(int)
        v = np.clip(np.rint((uv_d[..., 1] + 0.5) * self.scale - 0.5), 0, h - 1).astype(int)
        return mask[v, u]


def _sample(frame: _Frame, xu: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Colour (N, K, 3) at (N, K, 2) undistorted pixels (rows of evenly spaced points).

    Only each row's first, middle and last points go through the lens model; the others are
    interpolated (quadratic in the row index: the distortion is smooth over a profile, the
    error ~1e-3 px). Returns the colours, the distorted pixels (N, K, 2) and validity (N, K).
    """
    n, K = xu.shape[:2]
    j = np.array([0, (K - 1) / 2.0, K - 1])
    ends = np.stack([xu[:, 0], 0.5 * (xu[:, (K - 1) // 2] + xu[:, K // 2]), xu[:, -1]], axis=1)
    d = distort_px(frame.camera, ends)  # (N, 3, 2)
    x = np.arange(K, dtype=float)
    basis = np.stack(
        [
            (x - j[1]) * (x - j[2]) / ((j[0] - j[1]) * (j[0] - j[2])),
            (x - j[0]) * (x - j[2]) / ((j[1] - j[0]) * (j[1] - j[2])),
            (x - j[0]) * (x - j[1]) / ((j[2] - j[0]) * (j[2] - j[1])),
        ]
    )  # (3, K) Lagrange weights
    uv = np.einsum("nic,ik->nkc", d, basis).astype(np.float32)
    H, W = frame.bgr.shape[:2]
    ok: np.ndarray = (
        (uv[..., 0] >= 0) & (uv[..., 0] <= W - 1) & (uv[..., 1] >= 0) & (uv[..., 1] <= H - 1)
    )
    vals = cv2.remap(frame.bgr, uv[..., 0], uv[..., 1], cv2.INTER_LINEAR)
    vals = vals.astype(np.float32) * frame.gains.astype(np.float32)
    return vals, uv, ok


def _gradient_profiles(
    frame: _Frame,
    centres: np.ndarray,
    normal: np.ndarray,
    window: tuple[float, float],
    step: float,
    offsets: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Colour-gradient magnitude on profiles through `centres` (N, 2) along `normal`.

    Also returns the sampled colours (N, G + 4, 3) (two extra samples each end).

    Profile i covers centres[i] + (offsets[i] + k) * normal for k in `window` = (k_out, k_in)
    [px]. The magnitude is that of the 3-channel (grey-world gained) derivative along the
    profile after a [1, 2, 1] smoothing [grey / px]. Returns k (G,), g (N, G), a (N,) flag
    (the profile is inside the image and clear of the arm mask) and the colours.
    """
    k = np.arange(window[0] - 2 * step, window[1] + 2 * step + 1e-9, step)
    shift = np.zeros(len(centres)) if offsets is None else offsets
    pos = shift[:, None] + k[None, :]
    xu = centres[:, None, :] + pos[..., None] * normal
    vals, uv, ok_img = _sample(frame, xu)
    valid: np.ndarray = np.asarray(ok_img.all(axis=1))
    if frame.arm is not None:
        valid &= ~frame.lookup(frame.arm, uv).any(axis=1)
    sm = 0.25 * vals[:, :-2] + 0.5 * vals[:, 1:-1] + 0.25 * vals[:, 2:]
    gvec = (sm[:, 2:] - sm[:, :-2]) / (2.0 * step)
    return k[2:-2], np.sqrt((gvec * gvec).sum(axis=2)), valid, vals


def material_edges(vals: np.ndarray, step: float, min_chroma: float) -> np.ndarray:
    """(N, G) bool: where the colour changes in kind, not only in brightness.

    Across a shadow's edge or a grout line the floor's colour is scaled (the same
    chromaticity, c / |c|); across the pipe's outline it changes. `vals` (N, G + 4, 3) are
    profile colours as `_gradient_profiles` returns them; the means over 1.5-3.5 px either
    side of each gradient sample are compared.
    """
    a, b = int(round(1.5 / step)), int(round(3.5 / step))
    n, K, _ = vals.shape
    c = np.concatenate([np.zeros((n, 1, 3), vals.dtype), np.cumsum(vals, axis=1)], axis=1)
    i = np.arange(2, K - 2)  # the gradient samples' indices into vals
    lo_out, hi_out = np.clip(i - b, 0, K), np.clip(i - a + 1, 0, K)
    lo_in, hi_in = np.clip(i + a, 0, K), np.clip(i + b + 1, 0, K)
    out = (c[:, hi_out] - c[:, lo_out]) / np.maximum(hi_out - lo_out, 1)[None, :, None]
    inn = (c[:, hi_in] - c[:, lo_in]) / np.maximum(hi_in - lo_in, 1)[None, :, None]
    u_out = out / np.maximum(np.linalg.norm(out, axis=2, keepdims=True), 1e-6)
    u_in = inn / np.maximum(np.linalg.norm(inn, axis=2, keepdims=True), 1e-6)
    return np.linalg.norm(u_in - u_out, axis=2) >= min_chroma


def _pick_peaks(
    k: np.ndarray,
    g: np.ndarray,
    mode: str,
    strong: float,
    nms: int,
    noise: float = 0.0,
    allowed: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Sub-pixel edge position (N,) [px], strength (N,) and validity (N,) on each row of g.

    A peak is a local maximum of g that is the largest within `nms` samples either side.
    Among the peaks at least `strong` times the row's largest and `noise` times its median,
    mode "inner" takes the one of largest k, "outer" the one of smallest k; "max" takes the
    largest peak. `allowed` (N, G) bool restricts the candidates of "inner" and "outer".
    """
    n, G = g.shape
    peak = g >= maximum_filter1d(g, 2 * nms + 1, axis=1, mode="constant", cval=-1.0)
    peak[:, 0] = peak[:, -1] = False
    gmax = np.where(peak, g, 0.0).max(axis=1)
    if mode in ("inner", "outer"):
        floor = noise * np.median(g, axis=1)
        cand = peak & (g >= np.maximum(strong * gmax, floor)[:, None])
        if allowed is not None:
            cand &= allowed
        if mode == "inner":
            j = np.where(cand, np.arange(G)[None, :], -1).max(axis=1)
        else:
            j = np.where(cand, np.arange(G)[None, :], G).min(axis=1)
            j[j == G] = -1
    else:
        j = np.argmax(np.where(peak, g, -1.0), axis=1)
    rows = np.arange(n)
    ok = (j > 0) & (j < G - 1) & peak[rows, np.clip(j, 0, G - 1)]
    jj = np.clip(j, 1, G - 2)
    g0, gm, gp = g[rows, jj], g[rows, jj - 1], g[rows, jj + 1]
    den = gm - 2.0 * g0 + gp
    with np.errstate(invalid="ignore", divide="ignore"):
        frac = np.where(den < 0, 0.5 * (gm - gp) / den, 0.0)
    step = k[1] - k[0]
    return k[jj] + np.clip(frac, -0.5, 0.5) * step, g0, ok


def _profile_edges(
    frame: _Frame,
    centres: np.ndarray,
    normal: np.ndarray,
    window: tuple[float, float],
    cfg: EdgeConfig,
    offsets: np.ndarray | None = None,
    smooth_stations: bool = False,
    mode: str = "max",
    strong: float = 1.0,
    noise: float = 0.0,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """The edge on each profile (see `_gradient_profiles`), picked by `_pick_peaks`' mode.

    With `smooth_stations`, each profile's gradient is averaged [1, 2, 1] with its neighbours'
    (profiles aligned on a line). Returns edge points (N, 2), strengths (N,), validity (N,)
    and the mean gradient magnitude over the valid profiles.
    """
    k, g, valid, vals = _gradient_profiles(
        frame, centres, normal, window, cfg.sample_step_px, offsets
    )
    g = np.where(material_edges(vals, cfg.sample_step_px, cfg.min_chroma), g, 0.0)
    if smooth_stations and len(g) >= 3:
        w = valid.astype(float)[:, None]
        gw = g * w
        num = 2.0 * gw
        den = 2.0 * w
        num[1:] += gw[:-1]
        den[1:] += w[:-1]
        num[:-1] += gw[1:]
        den[:-1] += w[1:]
        g = np.where(den > 0, num / np.maximum(den, 1e-9), g)
    t, strength, ok = _pick_peaks(k, g, mode, strong=strong, nms=2, noise=noise)
    shift = np.zeros(len(centres)) if offsets is None else offsets
    pts = centres + (t + shift)[:, None] * normal
    valid &= ok
    mean_g = float(g[valid].mean()) if valid.any() else 0.0
    return pts, strength, valid, mean_g


def _aggregate_offsets(
    frame: _Frame,
    centres: np.ndarray,
    normal: np.ndarray,
    window: tuple[float, float],
    cfg: EdgeConfig,
) -> tuple[np.ndarray, np.ndarray] | None:
    """Edge offsets from the coarse line, from profiles summed over a few segments.

    Summing the aligned profiles of a segment (MARIS' histogram) averages noise and smears
    grout lines that cross at an angle; the limb is the innermost strong peak of the sum.
    Returns (points (S, 2) on the edge at each segment's middle, their strengths) or None.
    """
    k, g, valid, vals = _gradient_profiles(frame, centres, normal, window, cfg.sample_step_px)
    idx = np.flatnonzero(valid)
    if len(idx) < cfg.min_points:
        return None
    n_seg = int(np.clip(len(idx) // 20, 1, 4))
    groups = np.array_split(idx, n_seg)
    G = np.array([g[grp].mean(axis=0) for grp in groups])
    V = np.array([vals[grp].mean(axis=0) for grp in groups])
    allowed = material_edges(V, cfg.sample_step_px, cfg.min_chroma)
    t, strength, ok = _pick_peaks(
        k, G, "inner", strong=cfg.strong_fraction, nms=4, noise=cfg.noise_factor, allowed=allowed
    )
    if not ok.any():
        return None
    mids = np.array([centres[grp].mean(axis=0) for grp in groups])
    return (mids + t[:, None] * normal)[ok], strength[ok]


def fit_line_robust(
    pts: np.ndarray, tukey_px: float, init: np.ndarray | None = None, iterations: int = 4
) -> tuple[np.ndarray, np.ndarray]:
    """Tukey-weighted total least-squares line through (N, 2) points.

    Starts from `init` (3,) when given, else from the unweighted fit. Returns the line (3,),
    a^2 + b^2 = 1, sign arbitrary, and the (N,) bool inliers |r| < tukey_px.
    """
    line = init
    for _ in range(iterations):
        w = np.ones(len(pts))
        if line is not None:
            r = pts @ line[:2] + line[2]
            w = np.clip(1.0 - (r / tukey_px) ** 2, 0.0, None) ** 2
            if w.sum() < 1e-6:
                break
        sw = w.sum()
        c = (w @ pts) / sw
        d = pts - c
        sxx, syy, sxy = w @ (d[:, 0] ** 2), w @ (d[:, 1] ** 2), w @ (d[:, 0] * d[:, 1])
        phi = 0.5 * np.arctan2(2.0 * sxy, sxx - syy)  # direction of the largest scatter
        nrm = np.array([-np.sin(phi), np.cos(phi)])
        line = np.array([nrm[0], nrm[1], -nrm @ c])
    if line is None:
        raise ValueError("fit_line_robust needs at least 2 points")
    return line, np.abs(pts @ line[:2] + line[2]) < tukey_px


def _fit_limb(
    frame: _Frame,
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
    keep = frame.lookup(frame.roi, distort_px(frame.camera, centres + probe_px * n_in))
    centres = centres[keep]
    n_try = len(centres)
    if n_try < cfg.min_points:
        return None, f"only {n_try} profiles have the ROI on their inner side"
    wide = (-max(cfg.search_px, cfg.search_width * width), cfg.inner_px)
    agg = _aggregate_offsets(frame, centres, n_in, wide, cfg)
    if agg is None:
        return None, f"too few of {n_try} profiles are clear of the arm and the border"
    seg_pts, _ = agg
    # segments agreeing with the median offset from the coarse line fix its offset and,
    # when two or more agree, its direction; a segment on clutter is left out
    offs = (seg_pts - x0) @ n_in
    agree = np.abs(offs - np.median(offs)) <= cfg.segment_agree_px
    if agree.sum() >= 2:
        line, _ = fit_line_robust(seg_pts[agree], 1e9)
    else:
        line = np.array([n_in[0], n_in[1], -n_in @ (x0 + float(np.median(offs)) * n_in)])
    if line[:2] @ n_in < 0:
        line = -line
    pts, strength = np.zeros((0, 2)), np.zeros(0)
    for half in (cfg.refine_px, cfg.final_px):
        offsets = -(centres @ line[:2] + line[2])  # centre each profile on the current line
        p, s, ok, _ = _profile_edges(frame, centres, n_in, (-half, half), cfg, offsets, True)
        if ok.any():
            ok &= (s >= cfg.min_gradient) & (s >= cfg.rel_gradient * float(np.median(s[ok])))
        if ok.sum() < max(cfg.min_points, cfg.min_coverage * n_try):
            return None, f"{int(ok.sum())} of {n_try} profiles found an edge"
        pts, strength = p[ok], s[ok]
        line, _ = fit_line_robust(pts, cfg.tukey_px, line)
        if line[:2] @ n_in < 0:
            line = -line
    assert line is not None
    r = pts @ line[:2] + line[2]
    inl = np.abs(r) < cfg.tukey_px
    if inl.sum() < cfg.min_points:
        return None, f"only {int(inl.sum())} edge points agree on a line"
    q = pts[inl] - r[inl, None] * line[:2]  # feet on the line
    along = q @ np.array([line[1], -line[0]])
    ends = np.array([q[np.argmin(along)], q[np.argmax(along)]])
    rms = float(np.sqrt(np.mean(r[inl] ** 2)))
    return Line2D(line, ends, int(inl.sum()), rms, float(np.median(strength[inl]))), ""


def _blob_points(blob_hull: np.ndarray, shape: tuple[int, int], lut: np.ndarray) -> np.ndarray:
    """(N, 2) undistorted full-resolution pixels of the filled hull's ROI pixels."""
    h, w = shape
    x0, y0 = blob_hull.min(axis=0)
    x1, y1 = blob_hull.max(axis=0) + 1
    sub = np.zeros((y1 - y0, x1 - x0), np.uint8)
    cv2.fillConvexPoly(sub, blob_hull - [x0, y0], 1)
    vs, us = np.nonzero(sub)
    step = max(1, len(us) // 4000)
    return lut[vs[::step] + y0, us[::step] + x0].astype(float)


def _hull_points(blob_hull: np.ndarray, lut: np.ndarray, arm_near: np.ndarray | None) -> np.ndarray:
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
    arm_near = None
    if arm_mask is not None and arm_mask.any():
        arm_near = cv2.dilate(arm_mask.astype(np.uint8), np.ones((5, 5), np.uint8)) > 0
    frame = _Frame(bgr, np.asarray(gains, float), camera, scale, roi_mask, arm_mask, arm_near)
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
    frame: _Frame, hull: np.ndarray, lut: np.ndarray, cfg: EdgeConfig
) -> tuple[PipeLines | None, str]:
    P = _blob_points(hull, frame.roi.shape, lut)
    if len(P) < 10:
        return None, f"{len(P)} pixels"
    c = P.mean(axis=0)
    evals, evecs = np.linalg.eigh(np.cov((P - c).T))
    elong = float(np.sqrt(evals[1] / max(evals[0], 1e-9)))
    if elong < cfg.min_elongation:
        return None, f"not elongated (axes ratio {elong:.2f} < {cfg.min_elongation})"
    t = canonical_axis_direction(evecs[:, 1])
    m = np.array([-t[1], t[0]])
    H = _hull_points(hull, lut, frame.arm_near)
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
    R = _roi_points(frame.roi, lut)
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
        limb, why = _fit_limb(frame, x0, tl, n_in, a_rng, probe, width, cfg)
        if limb is None:
            return None, f"{'lower' if k == 0 else 'upper'} side: {why}"
        found.append(limb)
    return _pair(frame, found[0], found[1], R, lut, cfg)


def _roi_points(roi: np.ndarray, lut: np.ndarray) -> np.ndarray:
    vs, us = np.nonzero(roi)
    step = max(1, len(us) // 6000)
    return lut[vs[::step], us[::step]].astype(float)


def _pair(
    frame: _Frame, l1: Line2D, l2: Line2D, R: np.ndarray, lut: np.ndarray, cfg: EdgeConfig
) -> tuple[PipeLines | None, str]:
    """Check two limbs against each other; find the terminals."""
    from pipevision.limbs import angle_between_lines_deg

    ang = angle_between_lines_deg(l1.line, l2.line)
    if ang > cfg.max_pair_angle_deg:
        return None, f"limbs {ang:.1f} deg from parallel (max {cfg.max_pair_angle_deg})"
    up, lo = split_upper_lower(l1.line, l2.line)
    upper, lower = (l1, l2) if up is l1.line else (l2, l1)
    mid_u, mid_l = upper.endpoints.mean(axis=0), lower.endpoints.mean(axis=0)
    d_ul = float(lower.line @ np.append(mid_u, 1.0))
    d_lu = float(upper.line @ np.append(mid_l, 1.0))
    width = 0.5 * (d_ul + d_lu)
    if not (d_ul > 0 and d_lu > 0) or width < cfg.min_width_px:
        return None, f"limbs do not enclose a pipe (width {width:.1f} px)"
    terminals = _terminals(frame, upper, lower, R, cfg)
    terminals.sort(key=lambda ln: -ln.contrast)
    return PipeLines(upper, lower, tuple(terminals), width), ""


def _terminals(
    frame: _Frame, upper: Line2D, lower: Line2D, R: np.ndarray, cfg: EdgeConfig
) -> list[Line2D]:
    """Terminal lines at the ends of the pipe that are neither cut by the border nor the arm."""
    mid = upper.line - lower.line  # the bisector between the limbs
    mid = mid / np.hypot(mid[0], mid[1])
    t = canonical_axis_direction(np.array([mid[1], -mid[0]]))
    m = np.array([-t[1], t[0]])
    c = np.vstack([upper.endpoints, lower.endpoints]).mean(axis=0)
    o = c - (mid @ np.append(c, 1.0)) * mid[:2]  # on the bisector
    s_u = _across(upper.line, o, t, m, 0.0)
    s_l = _across(lower.line, o, t, m, 0.0)
    half_w = 0.5 * abs(s_u - s_l)
    a_r, s_r = (R - o) @ t, (R - o) @ m
    inside = np.abs(s_r) < 0.8 * half_w
    if inside.sum() < 3:
        return []
    out = []
    for sign, a_end in ((-1.0, float(a_r[inside].min())), (1.0, float(a_r[inside].max()))):
        term = _terminal(frame, upper, lower, o, sign * t, m, a_end * sign, cfg)
        if term is not None:
            out.append(term)
    return out


def _across(line: np.ndarray, o: np.ndarray, t: np.ndarray, m: np.ndarray, a: float) -> float:
    """S where the line crosses o + a t + s m."""
    p = o + a * t
    return float(-(line[:2] @ p + line[2]) / (line[:2] @ m))


def _terminal(
    frame: _Frame,
    upper: Line2D,
    lower: Line2D,
    o: np.ndarray,
    t_out: np.ndarray,
    m: np.ndarray,
    a_end: float,
    cfg: EdgeConfig,
) -> Line2D | None:
    """The terminal at o + a_end t_out (t_out points out of the pipe), or None."""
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
    # 1. the summed profiles of the stations find the outer outline: when the cap faces the
    # camera, the rim between the cap face and the body is a second (often stronger) edge
    # inside it; the outline is the outermost strong peak of the sum.
    wide = (-reach, cfg.inner_px)
    k, g, valid, vals = _gradient_profiles(frame, centres, n_in, wide, cfg.sample_step_px)
    if valid.sum() < 5:
        return None
    G = g[valid].mean(axis=0, keepdims=True)
    allowed = material_edges(
        vals[valid].mean(axis=0, keepdims=True), cfg.sample_step_px, cfg.min_chroma
    )
    t0, g0, ok0 = _pick_peaks(
        k, G, "outer", cfg.terminal_strong_fraction, 4, cfg.noise_factor, allowed
    )
    if not ok0[0]:
        return None
    mean_abs = float(np.median(G))  # the background level the end must stand above
    # 2. per profile, around it: a robust quadratic through the sub-pixel edges
    a_fit = np.full(len(s), a_end - float(t0[0]))
    for half_len in (cfg.refine_px, cfg.final_px):
        offsets = -(a_fit - a_end)  # along n_in = -t_out
        p, strength, ok, _ = _profile_edges(
            frame, centres, n_in, (-half_len, half_len), cfg, offsets
        )
        if ok.sum() < 5:
            return None
        a_i = (p - o) @ t_out - a_end
        coef, inl = _fit_quadratic(s[ok] - s_mid, a_i[ok], cfg.tukey_px)
        if inl.sum() < 5:
            return None
        a_fit = a_end + np.polyval(coef, s - s_mid)
    st = float(np.median(strength[ok][inl]))
    if st < cfg.terminal_min_ratio * mean_abs or st < cfg.terminal_rel_gradient * min(
        upper.contrast, lower.contrast
    ):
        return None
    c2, c1, c0 = coef
    lim = cfg.terminal_span * half
    s_star = -c1 / (2.0 * c2) if abs(c2) > 1e-9 else 0.0
    s_star = float(np.clip(s_star, -lim, lim))
    slope = c1 + 2.0 * c2 * s_star
    a_star = float(np.polyval(coef, s_star))
    P = o + (a_end + a_star) * t_out + (s_mid + s_star) * m
    d = m + slope * t_out
    d = d / np.linalg.norm(d)
    nrm = np.array([-d[1], d[0]])
    if nrm @ n_in < 0:
        nrm = -nrm
    line = np.array([nrm[0], nrm[1], -nrm @ P])
    res = a_i[ok][inl] - np.polyval(coef, s[ok][inl] - s_mid)
    ends = np.array([P - lim * d, P + lim * d])
    rms = float(np.sqrt(np.mean(res**2)))
    return Line2D(line, ends, int(inl.sum()), rms, st)


def _fit_quadratic(x: np.ndarray, y: np.ndarray, tukey: float) -> tuple[np.ndarray, np.ndarray]:
    """Tukey-weighted least-squares y = c2 x^2 + c1 x + c0; (coefficients, inliers)."""
    w = np.ones(len(x))
    A = np.column_stack([x**2, x, np.ones_like(x)])
    coef = np.zeros(3)
    for _ in range(6):
        sw = np.sqrt(w)
        coef = np.linalg.lstsq(A * sw[:, None], y * sw, rcond=None)[0]
        r = y - A @ coef
        w = np.clip(1.0 - (r / tukey) ** 2, 0.0, None) ** 2
        if w.sum() < 3:
            break
    return coef, np.abs(y - A @ coef) < tukey
