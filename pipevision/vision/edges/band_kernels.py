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

`terminal_pass` adds a predicted terminal's checks (the end region inside the image, clear of
the arm), its pass along the axis and the robust quadratic through the edges: Tukey
reweighting as `kernels.tukey_quadratic`, each solve by the 3x3 normal equations in a scaled
abscissa (`solve_quadratic`) instead of LAPACK's least squares.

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
    step = k[1] - k[0]
    vals, g = kern.colour_gradients(raw, gains, step)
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
    n = x.shape[0]
    w = np.ones(n)
    coef = np.zeros(3)
    for _ in range(6):
        c, solved = solve_quadratic(x, y, w)
        if solved:
            coef = c
        tot = 0.0
        for i in range(n):
            r = (y[i] - ((coef[0] * x[i] + coef[1]) * x[i] + coef[2])) / tukey
            w[i] = max(1.0 - r * r, 0.0) ** 2
            tot += w[i]
        if tot < 3:
            break
    inl = np.empty(n, np.bool_)
    for i in range(n):
        inl[i] = abs(y[i] - ((coef[0] * x[i] + coef[1]) * x[i] + coef[2])) < tukey
    return coef, inl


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
