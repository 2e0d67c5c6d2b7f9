"""Compiled passes of the tracking mode: a whole band pass, and a terminal's pass and fit.

The detection's passes (`pipevision.vision.edges.profiles.profile_edges`) go from numpy to
the kernels and back five times per pass and read the samples with `cv2.remap`; a tracked
image makes only three or four short passes, so that glue was most of its time. Here one call
does a pass from the stations to the edge points:

1. the profile rows centre + (offset + k) normal (`profile_map`: the first, middle and last
   sample of each row through the lens, `distort_radtan`, the others by the quadratic through
   them), the arm test (`rows_touching`);
2. bilinear samples of the raw image, rounded to uint8 (`sample_bilinear`). OpenCV 5's
   `cv2.remap` (INTER_LINEAR, float maps) interpolates in float and rounds: the same value
   except for a few ties in a million samples (one grey level; `tests/test_band_kernels.py`);
3. gains and gradients, the material test, the station smoothing, the peaks: the detection's
   kernels (`pipevision.vision.edges.kernels`), called as they are.

`tukey_quadratic_ne` is `kernels.tukey_quadratic` with each solve by the 3x3 normal equations
in a scaled abscissa (`solve_quadratic`) instead of LAPACK's least squares. The fits after the
passes are in `pipevision.vision.edges.band_fits`.

Only the radial-tangential lens models (plumb_bob, rational_polynomial) are compiled; the
callers use the detection's passes for an equidistant camera.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from pipevision.vision.edges import kernels as kern

_F32 = np.float32
_U = np.uint64


@numba.njit(cache=True, nogil=True)
def sample_bilinear(bgr: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """(N, K, 3) uint8 bilinear samples of a C-contiguous (H, W, 3) uint8 image at (N, K, 2) pixels.

    Interpolated in float32 (along u, then v) and rounded half to even; a neighbour beyond the
    last row or column counts as 0 (its weight is 0 for samples inside the image). Samples
    outside the image are 0.
    """
    H, W = bgr.shape[0], bgr.shape[1]
    n, K = uv.shape[0], uv.shape[1]
    out = np.zeros((n, K, 3), np.uint8)
    img = bgr.reshape(-1)  # C-contiguous (the callers make sure)
    # unsigned indices: numba skips the negative-index wraparound test on each load
    row, three = _U(3 * W), _U(3)
    for i in range(n):
        for k in range(K):
            u, v = uv[i, k, 0], uv[i, k, 1]
            if not (u >= 0 and v >= 0 and u <= W - 1 and v <= H - 1):
                continue
            x0, y0 = int(u), int(v)  # u, v >= 0: truncation is the floor
            fx, fy = u - _F32(x0), v - _F32(y0)
            b00 = _U(y0) * row + three * _U(x0)
            dx = three if x0 < W - 1 else _U(0)
            dy = row if y0 < H - 1 else _U(0)
            for c in range(3):
                b = b00 + _U(c)
                p00, p01 = _F32(img[b]), _F32(img[b + dx])
                p10, p11 = _F32(img[b + dy]), _F32(img[b + dy + dx])
                top = p00 + fx * (p01 - p00)
                bot = p10 + fx * (p11 - p10)
                out[i, k, c] = np.uint8(np.rint(top + fy * (bot - top)))
    return out


@numba.njit(cache=True, nogil=True)
def band_pass(
    bgr: np.ndarray,
    gains: np.ndarray,
    lens: np.ndarray,
    D: np.ndarray,
    centres: np.ndarray,
    normals: np.ndarray,
    offsets: np.ndarray,
    k: np.ndarray,
    arm: np.ndarray,
    has_arm: bool,
    scale: float,
    min_chroma: float,
    smooth: bool,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """`profiles.profile_edges` in one call: edge points (N, 2), strengths (N,), validity (N,).

    Args:
        bgr: (H, W, 3) uint8 raw image.
        gains: (3,) float32 grey-world gains.
        lens: (4,) fx, fy, cx, cy of the full-resolution camera.
        D: (5,) or (8,) radial-tangential distortion coefficients.
        centres: (N, 2) stations (undistorted px).
        normals: (N, 2) each profile's unit direction.
        offsets: (N,) each profile's shift along its normal [px].
        k: (K,) sample offsets along the profile [px], two extra samples at each end (as
            `gradient_profiles` builds them: evenly spaced by the sample step).
        arm: (h, w) bool arm mask at `scale` of the full resolution.
        has_arm: False: no arm (`arm` is not read).
        scale: ROI resolution / full resolution.
        min_chroma: the material test's chromaticity change.
        smooth: average each gradient with its valid neighbours' (stations along a line).
    """
    n, K = centres.shape[0], k.shape[0]
    vals, g, valid = profiles(bgr, gains, lens, D, centres, normals, offsets, k, arm, has_arm,
                              scale)  # fmt: skip
    step = k[1] - k[0]
    allowed = kern.material_mask(vals, step, min_chroma)
    G = g.shape[1]
    gm = np.empty((n, G))
    for i in range(n):
        for j in range(G):
            gm[i, j] = g[i, j] if allowed[i, j] else 0.0
    if smooth and n >= 3:
        gm = kern.smooth_across(gm, valid)
    no_mask = np.zeros((1, 1), np.bool_)
    t, strength, ok = kern.pick_peaks(k[2 : K - 2], gm, 0, 1.0, 2, 0.0, no_mask, False)
    pts = np.empty((n, 2))
    for i in range(n):
        for c in range(2):
            pts[i, c] = centres[i, c] + (t[i] + offsets[i]) * normals[i, c]
        ok[i] = ok[i] and valid[i]
    return pts, strength, ok


@numba.njit(cache=True, nogil=True)
def profiles(
    bgr: np.ndarray,
    gains: np.ndarray,
    lens: np.ndarray,
    D: np.ndarray,
    centres: np.ndarray,
    normals: np.ndarray,
    offsets: np.ndarray,
    k: np.ndarray,
    arm: np.ndarray,
    has_arm: bool,
    scale: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """`profiles.gradient_profiles`: gained colours (N, K, 3), gradients (N, K - 4), valid (N,).

    The arguments are those of `band_pass`.
    """
    n, K = centres.shape[0], k.shape[0]
    H, W = bgr.shape[0], bgr.shape[1]
    ends = np.empty((3 * n, 2))
    a0, b0, b1, a2 = k[0], k[(K - 1) // 2], k[K // 2], k[K - 1]
    for i in range(n):
        for c in range(2):
            p, d, s = centres[i, c], normals[i, c], offsets[i]
            ends[3 * i, c] = p + (s + a0) * d
            ends[3 * i + 1, c] = 0.5 * ((p + (s + b0) * d) + (p + (s + b1) * d))
            ends[3 * i + 2, c] = p + (s + a2) * d
    ends_d = kern.distort_radtan(ends, lens[0], lens[1], lens[2], lens[3], D)
    uv, valid = kern.profile_map(ends_d.reshape((n, 3, 2)), K, W, H)
    if has_arm and n > 0:
        touch = kern.rows_touching(arm, uv, scale)
        for i in range(n):
            valid[i] = valid[i] and not touch[i]
    raw = sample_bilinear(bgr, uv)
    vals, g = kern.colour_gradients(raw, gains, k[1] - k[0])
    return vals, g, valid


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
        u, wi = x[i] / sc, w[i]
        up = wi
        for p in range(5):
            S[p] += up
            if p < 3:
                b[p] += up * y[i]
            up *= u
    # the matrix [[S4, S3, S2], [S3, S2, S1], [S2, S1, S0]] for (c2 s^2, c1 s, c0)
    A = np.empty((3, 3))
    for r in range(3):
        for c in range(3):
            A[r, c] = S[4 - r - c]
    rhs = np.array([b[2], b[1], b[0]])
    L = np.zeros((3, 3))
    tol = 1e-12 * max(S[0], 1e-300)
    for r in range(3):
        for c in range(r + 1):
            acc = A[r, c]
            for q in range(c):
                acc -= L[r, q] * L[c, q]
            if r == c:
                if acc <= tol:
                    return np.zeros(3), False
                L[r, r] = math.sqrt(acc)
            else:
                L[r, c] = acc / L[c, c]
    z = np.empty(3)
    for r in range(3):
        acc = rhs[r]
        for q in range(r):
            acc -= L[r, q] * z[q]
        z[r] = acc / L[r, r]
    sol = np.empty(3)
    for r in range(2, -1, -1):
        acc = z[r]
        for q in range(r + 1, 3):
            acc -= L[q, r] * sol[q]
        sol[r] = acc / L[r, r]
    return np.array([sol[0] / (sc * sc), sol[1] / sc, sol[2]]), True


@numba.njit(cache=True, nogil=True)
def tukey_quadratic_ne(x: np.ndarray, y: np.ndarray, tukey: float) -> tuple[np.ndarray, np.ndarray]:
    """`kernels.tukey_quadratic` with each solve by `solve_quadratic`; (coef (3,), inliers).

    A singular system keeps the last coefficients (zeros at the first solve).
    """
    w = np.ones(x.shape[0])
    coef = np.zeros(3)
    for _ in range(6):
        c, solved = solve_quadratic(x, y, w)
        if solved:
            coef = c
        if kern.tukey_reweight(x, y, coef, tukey, w) < 3:
            break
    return coef, kern.quadratic_inliers(x, y, coef, tukey)


@numba.njit(cache=True, nogil=True)
def box_extent(
    frame_oa: np.ndarray, a_lim: np.ndarray, s_lim: np.ndarray, s_mid: float, lens: np.ndarray,
    D: np.ndarray,
) -> np.ndarray:  # fmt: skip
    """The distorted extent of a box in the axis frame (`band_search.band_box`).

    `frame_oa` (6,) is o, t, m; the box spans a_lim (2,) along t and s_lim (2,) along m; its
    outline is sampled at 5 points a side (the lens bends it). Returns (6,) u_min, v_min,
    u_max, v_max of the outline and u, v of o + s_mid m [full-resolution px].
    """
    o, t, m = frame_oa[0:2], frame_oa[2:4], frame_oa[4:6]
    corners = np.empty((4, 2))
    for q, (i, j) in enumerate(((0, 0), (0, 1), (1, 1), (1, 0))):
        for c in range(2):
            corners[q, c] = o[c] + a_lim[i] * t[c] + s_lim[j] * m[c]
    pts = np.empty((21, 2))
    for q in range(4):
        nxt = (q + 1) % 4
        for f in range(5):
            for c in range(2):
                pts[5 * q + f, c] = corners[q, c] + 0.25 * f * (corners[nxt, c] - corners[q, c])
    for c in range(2):
        pts[20, c] = o[c] + s_mid * m[c]
    uv = kern.distort_radtan(pts, lens[0], lens[1], lens[2], lens[3], D)
    out = np.array([np.inf, np.inf, -np.inf, -np.inf, uv[20, 0], uv[20, 1]])
    for q in range(20):
        for c in range(2):
            out[c] = min(out[c], uv[q, c])
            out[2 + c] = max(out[2 + c], uv[q, c])
    return out


@numba.njit(cache=True, nogil=True)
def mask_at(mask: np.ndarray, at: np.ndarray, u: float, v: float, scale: float) -> bool:
    """`SearchFrame.lookup` of one full-resolution distorted pixel in a part of a mask.

    `mask` (h, w) bool covers the ROI-resolution pixels from at[0], at[1] (x, y) of an image
    at[2] x at[3] (width, height) pixels; the image is False outside it.
    """
    if np.isnan(u) or np.isnan(v):
        return False  # no pixel (int() of NaN is undefined)
    uu = int(min(max(np.rint((u + 0.5) * scale - 0.5), 0), at[2] - 1)) - at[0]
    vv = int(min(max(np.rint((v + 0.5) * scale - 0.5), 0), at[3] - 1)) - at[1]
    return 0 <= uu < mask.shape[1] and 0 <= vv < mask.shape[0] and mask[vv, uu]


@numba.njit(cache=True, nogil=True)
def roi_fill(
    R: np.ndarray, frame_oa: np.ndarray, s_lim: np.ndarray, s_frac: np.ndarray, step: float,
    roi: np.ndarray, roi_at: np.ndarray, lens: np.ndarray, D: np.ndarray, scale: float,
) -> tuple[int, float, float, float]:  # fmt: skip
    """The ROI test of `band_search.search_bands`: (ROI points near the axis, a_lo, a_hi, fill).

    `R` (N, 2) are ROI points (undistorted px); near: between s_lim (2,) widened by half the
    width either side; a_lo, a_hi their extent along t; fill: the fraction of the grid every
    `step` along t over that extent, at s_lim[0] + s_frac (F,) x width across, that falls on
    the (h, w) bool `roi` at `scale` (placed in its image by `roi_at`, as `mask_at`).
    """
    o, t, m = frame_oa[0:2], frame_oa[2:4], frame_oa[4:6]
    width = s_lim[1] - s_lim[0]
    lo_s, hi_s = s_lim[0] - 0.5 * width, s_lim[1] + 0.5 * width
    n_near = 0
    lo, hi = np.inf, -np.inf
    for i in range(R.shape[0]):
        dx, dy = R[i, 0] - o[0], R[i, 1] - o[1]
        s = dx * m[0] + dy * m[1]
        if lo_s < s < hi_s:
            a = dx * t[0] + dy * t[1]
            n_near += 1
            lo, hi = min(lo, a), max(hi, a)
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
    uv = kern.distort_radtan(grid, lens[0], lens[1], lens[2], lens[3], D)
    hits = 0
    for i in range(uv.shape[0]):
        hits += mask_at(roi, roi_at, uv[i, 0], uv[i, 1], scale)
    return n_near, lo, hi, hits / max(uv.shape[0], 1)
