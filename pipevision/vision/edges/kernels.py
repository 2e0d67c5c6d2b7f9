"""Compiled inner loops of the edge profiles: sample maps, colour gradients, material test, peaks.

The edge stage samples a few hundred short profiles per image in three passes; as numpy the
time went into dozens of small temporaries per pass, so each step is one fused numba loop over
the profiles here (`pipevision.sim.render.shading` is the same style). The arithmetic follows the
numpy formulation it replaces step for step
(`pipevision.vision.edges.profiles` documents what each computes):
gradients in float32 as before, box means in float64.

Array conventions: N profiles of K samples each, G = K - 4 gradient samples (two lost at each
end to the [1, 2, 1] smoothing and the central difference), colours (N, K, 3) BGR.
"""

from __future__ import annotations

import math

import numba
import numpy as np

_F32 = np.float32


@numba.njit(cache=True)
def profile_map(
    ends_px: np.ndarray, n_samples: int, width: int, height: int
) -> tuple[np.ndarray, np.ndarray]:
    """(N, K, 2) float32 distorted sample pixels and (N,) bool in-image flags.

    `ends_px` (N, 3, 2) are each profile's first, middle and last samples through the lens
    model [px]; the others are interpolated by the quadratic through them (Lagrange weights
    in the sample index). A profile is in the image when all its samples are.
    """
    n = ends_px.shape[0]
    K = n_samples
    j0, j1, j2 = 0.0, (K - 1) / 2.0, K - 1.0
    basis = np.empty((3, K))
    for k in range(K):
        x = float(k)
        basis[0, k] = (x - j1) * (x - j2) / ((j0 - j1) * (j0 - j2))
        basis[1, k] = (x - j0) * (x - j2) / ((j1 - j0) * (j1 - j2))
        basis[2, k] = (x - j0) * (x - j1) / ((j2 - j0) * (j2 - j1))
    uv = np.empty((n, K, 2), np.float32)
    ok = np.ones(n, np.bool_)
    w1, h1 = _F32(width - 1), _F32(height - 1)
    for i in range(n):
        for k in range(K):
            for c in range(2):
                s = (
                    ends_px[i, 0, c] * basis[0, k]
                    + ends_px[i, 1, c] * basis[1, k]
                    + ends_px[i, 2, c] * basis[2, k]
                )
                uv[i, k, c] = _F32(s)
            u, v = uv[i, k, 0], uv[i, k, 1]
            if not (u >= 0 and u <= w1 and v >= 0 and v <= h1):
                ok[i] = False
    return uv, ok


@numba.njit(cache=True)
def rows_touching(mask: np.ndarray, uv: np.ndarray, scale: float) -> np.ndarray:
    """(N,) bool: profile i has a sample whose nearest pixel of the scaled `mask` is set.

    `uv` (N, K, 2) are full-resolution pixels; `mask` (h, w) bool is at `scale` times that.
    A profile with a NaN sample counts as touching (it is dropped).
    """
    h, w = mask.shape
    n, K = uv.shape[0], uv.shape[1]
    out = np.zeros(n, np.bool_)
    s = _F32(scale)
    half = _F32(0.5)
    for i in range(n):
        for k in range(K):
            if np.isnan(uv[i, k, 0]) or np.isnan(uv[i, k, 1]):
                out[i] = True  # no pixel to look up (int() of NaN is undefined): dropped
                break
            u = int(min(max(np.rint((uv[i, k, 0] + half) * s - half), 0), w - 1))
            v = int(min(max(np.rint((uv[i, k, 1] + half) * s - half), 0), h - 1))
            if mask[v, u]:
                out[i] = True
                break
    return out


@numba.njit(cache=True)
def colour_gradients(raw: np.ndarray, gains: np.ndarray, step: float) -> tuple[np.ndarray, ...]:
    """Gained colours (N, K, 3) float32 and gradient magnitudes (N, G) float32 [grey / px].

    `raw` (N, K, 3) uint8 samples, `gains` (3,) float32 grey-world gains. The magnitude is the
    Euclidean norm over the channels of the central difference, after a [1, 2, 1] / 4 smoothing
    along the profile, divided by the sample spacing 2 `step`.
    """
    n, K = raw.shape[0], raw.shape[1]
    vals = np.empty((n, K, 3), np.float32)
    for i in range(n):
        for k in range(K):
            for c in range(3):
                vals[i, k, c] = _F32(raw[i, k, c]) * gains[c]
    G = K - 4
    g = np.empty((n, max(G, 0)), np.float32)
    q, hlf = _F32(0.25), _F32(0.5)
    den = _F32(2.0 * step)
    for i in range(n):
        for j in range(G):
            acc = _F32(0.0)
            for c in range(3):
                # sm[m] = 0.25 v[m] + 0.5 v[m + 1] + 0.25 v[m + 2]; gradient at m = j + 1
                s_hi = q * vals[i, j + 2, c] + hlf * vals[i, j + 3, c] + q * vals[i, j + 4, c]
                s_lo = q * vals[i, j, c] + hlf * vals[i, j + 1, c] + q * vals[i, j + 2, c]
                d = (s_hi - s_lo) / den
                acc += d * d
            g[i, j] = math.sqrt(acc)
    return vals, g


@numba.njit(cache=True)
def _unit_mean(S: np.ndarray, lo: int, hi: int, out: np.ndarray) -> None:
    """The unit-length mean colour of samples lo..hi - 1 from running sums S (K + 1, 3)."""
    n = max(hi - lo, 1)
    for c in range(3):
        out[c] = (S[hi, c] - S[lo, c] if hi > lo else 0.0) / n
    nrm = max(math.sqrt(out[0] ** 2 + out[1] ** 2 + out[2] ** 2), 1e-6)
    for c in range(3):
        out[c] = out[c] / nrm


@numba.njit(cache=True)
def material_mask(vals: np.ndarray, step: float, min_chroma: float) -> np.ndarray:
    """(N, G) bool: the chromaticity either side of each gradient sample differs.

    The mean colours over 1.5-3.5 px before and after gradient sample j (profile index j + 2),
    each normalised to unit length, differ by at least `min_chroma` (Euclidean).

    The window sums are differences of each row's running sums in float64: exact (the float32
    samples of one channel are multiples of one power of two, far fewer than 2^29 of them), so
    the same as summing each window in turn. A window inside the row is the inner one of one
    sample and the outer one of another: its unit mean is computed once.
    """
    a = int(round(1.5 / step))
    b = int(round(3.5 / step))
    n, K = vals.shape[0], vals.shape[1]
    G = K - 4
    out = np.zeros((n, max(G, 0)), np.bool_)
    L = b - a + 1  # the window length
    n_win = max(K - L + 1, 0)
    S = np.empty((K + 1, 3))
    U = np.empty((max(n_win, 1), 3))  # unit means of the windows start..start + L - 1
    u_out = np.empty(3)
    u_in = np.empty(3)
    for i in range(n):
        for c in range(3):
            S[0, c] = 0.0
        for m in range(K):
            for c in range(3):
                S[m + 1, c] = S[m, c] + vals[i, m, c]
        for w0 in range(n_win):
            _unit_mean(S, w0, w0 + L, U[w0])
        for j in range(G):
            idx = j + 2
            lo_o, hi_o = min(max(idx - b, 0), K), min(max(idx - a + 1, 0), K)
            lo_i, hi_i = min(max(idx + a, 0), K), min(max(idx + b + 1, 0), K)
            if idx - b >= 0 and idx - a + 1 <= K and L > 0:
                for c in range(3):
                    u_out[c] = U[lo_o, c]
            else:
                _unit_mean(S, lo_o, hi_o, u_out)
            if idx + a >= 0 and idx + b + 1 <= K and L > 0:
                for c in range(3):
                    u_in[c] = U[lo_i, c]
            else:
                _unit_mean(S, lo_i, hi_i, u_in)
            d2 = 0.0
            for c in range(3):
                d = u_in[c] - u_out[c]
                d2 += d * d
            out[i, j] = math.sqrt(d2) >= min_chroma
    return out


@numba.njit(cache=True)
def smooth_across(g: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """Each profile's gradient averaged [1, 2, 1] with its valid neighbours' (N, G)."""
    n, G = g.shape
    out = np.empty((n, G), np.float64)
    for i in range(n):
        wi = 1.0 if valid[i] else 0.0
        wl = 1.0 if i > 0 and valid[i - 1] else 0.0
        wr = 1.0 if i < n - 1 and valid[i + 1] else 0.0
        den = 2.0 * wi + wl + wr
        for j in range(G):
            if den > 0:
                num = 2.0 * g[i, j] * wi
                if wl > 0:
                    num += g[i - 1, j]
                if wr > 0:
                    num += g[i + 1, j]
                out[i, j] = num / max(den, 1e-9)
            else:
                out[i, j] = g[i, j]
    return out


@numba.njit(cache=True)
def pick_peaks(
    k: np.ndarray,
    g: np.ndarray,
    mode: int,
    strong: float,
    nms: int,
    noise: float,
    allowed: np.ndarray,
    use_allowed: bool,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Sub-pixel edge position (N,) [px], strength (N,) and validity (N,) on each row of g.

    mode 0 "max": the largest peak; 1 "inner": among the strong peaks the one of largest k;
    2 "outer": the one of smallest k (`pipevision.vision.edges.profiles.pick_peaks`).
    """
    n, G = g.shape
    pos = np.empty(n)
    strength = np.empty(n)
    ok = np.zeros(n, np.bool_)
    peak = np.zeros(G, np.bool_)
    dk = k[1] - k[0]
    for i in range(n):
        row = g[i]
        gmax = 0.0
        for j in range(G):
            lo, hi = max(j - nms, 0), min(j + nms + 1, G)
            is_peak = 0 < j < G - 1
            if is_peak:
                for m in range(lo, hi):
                    if row[m] > row[j]:
                        is_peak = False
                        break
            peak[j] = is_peak
            if is_peak and row[j] > gmax:
                gmax = row[j]
        best = -1
        if mode == 0:
            top = -1.0
            for j in range(G):
                if peak[j] and row[j] > top:
                    top, best = row[j], j
        else:
            floor = noise * np.median(row)
            thr = max(strong * gmax, floor)
            rng = range(G - 1, -1, -1) if mode == 1 else range(G)
            for j in rng:
                if peak[j] and row[j] >= thr and (not use_allowed or allowed[i, j]):
                    best = j
                    break
        ok[i] = 0 < best < G - 1 and peak[best]
        jj = min(max(best, 1), G - 2)
        g0, gm, gp = row[jj], row[jj - 1], row[jj + 1]
        den = gm - 2.0 * g0 + gp
        frac = 0.5 * (gm - gp) / den if den < 0 else 0.0
        pos[i] = k[jj] + min(max(frac, -0.5), 0.5) * dk
        strength[i] = g0
    return pos, strength, ok


@numba.njit(cache=True)
def distort_radtan(
    xu: np.ndarray, fx: float, fy: float, cx: float, cy: float, D: np.ndarray
) -> np.ndarray:
    """(M, 2) distorted pixels of (M, 2) undistorted ones, plumb_bob / rational_polynomial.

    The model of `pipevision.lens` (`radial_tangential`), term for term; `D` holds 5 or 8
    coefficients (k1, k2, p1, p2, k3[, k4, k5, k6]).
    """
    k1, k2, p1, p2, k3 = D[0], D[1], D[2], D[3], D[4]
    k4, k5, k6 = (D[5], D[6], D[7]) if D.size == 8 else (0.0, 0.0, 0.0)
    out = np.empty((xu.shape[0], 2))
    for i in range(xu.shape[0]):
        x = (xu[i, 0] - cx) / fx
        y = (xu[i, 1] - cy) / fy
        r2 = x * x + y * y
        num = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
        den = 1.0 + r2 * (k4 + r2 * (k5 + r2 * k6))
        g = num / den
        xd = x * g + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x)
        yd = y * g + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y
        out[i, 0] = fx * xd + cx
        out[i, 1] = fy * yd + cy
    return out


@numba.njit(cache=True)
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


@numba.njit(cache=True)
def tukey_quadratic(x: np.ndarray, y: np.ndarray, tukey: float) -> tuple[np.ndarray, np.ndarray]:
    """Tukey-weighted least squares y = c0 x^2 + c1 x + c2 over (N,) x, y; (coef (3,), inliers).

    Six reweighted least-squares solves (SVD, numpy's cut-off), stopping early when the
    weights sum to less than 3; inliers are |residual| < tukey.
    """
    n = x.shape[0]
    A = np.empty((n, 3))
    for i in range(n):
        A[i, 0], A[i, 1], A[i, 2] = x[i] ** 2, x[i], 1.0
    w = np.ones(n)
    coef = np.zeros(3)
    Aw = np.empty((n, 3))
    yw = np.empty(n)
    rcond = np.finfo(np.float64).eps * max(n, 3)
    for _ in range(6):
        for i in range(n):
            sw = math.sqrt(w[i])
            Aw[i, 0], Aw[i, 1], Aw[i, 2] = A[i, 0] * sw, A[i, 1] * sw, A[i, 2] * sw
            yw[i] = y[i] * sw
        coef[:] = np.linalg.lstsq(Aw, yw, rcond)[0]
        if tukey_reweight(x, y, coef, tukey, w) < 3:
            break
    return coef, quadratic_inliers(x, y, coef, tukey)


@numba.njit(cache=True)
def tukey_reweight(
    x: np.ndarray, y: np.ndarray, coef: np.ndarray, tukey: float, w: np.ndarray
) -> float:
    """Tukey's biweights (into `w`) of the residuals of y = c0 x^2 + c1 x + c2; their sum."""
    tot = 0.0
    for i in range(x.shape[0]):
        r = (y[i] - (x[i] ** 2 * coef[0] + x[i] * coef[1] + coef[2])) / tukey
        w[i] = max(1.0 - r * r, 0.0) ** 2
        tot += w[i]
    return tot


@numba.njit(cache=True)
def quadratic_inliers(x: np.ndarray, y: np.ndarray, coef: np.ndarray, tukey: float) -> np.ndarray:
    """(N,) bool: |y - (c0 x^2 + c1 x + c2)| < tukey."""
    inl = np.empty(x.shape[0], np.bool_)
    for i in range(x.shape[0]):
        inl[i] = abs(y[i] - (x[i] ** 2 * coef[0] + x[i] * coef[1] + coef[2])) < tukey
    return inl


@numba.njit(cache=True, nogil=True)
def mask_points(mask: np.ndarray, lut: np.ndarray, most: int) -> np.ndarray:
    """(M, 2) float64 table entries `lut` (h, w, 2) of every step-th set pixel of `mask` (h, w).

    Row by row as np.nonzero orders them; step = max(1, count // most) (`limbs.roi_points`,
    the detection's and the tracked search's ROI pixels).
    """
    h, w = mask.shape
    count = 0
    for v in range(h):
        for u in range(w):
            count += mask[v, u]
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
