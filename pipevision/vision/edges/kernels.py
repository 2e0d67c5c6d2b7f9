"""The compiled edge pass: profile rows through the lens, samples, colour gradients, peaks.

Detection and tracking make every profile pass here (`edge_pass`, or `profiles` when the
caller sums the rows first): as numpy the time went into dozens of small temporaries per pass,
so each step is one fused numba loop (`pipevision.sim.render.shading` is the same style);
`pipevision.vision.edges.profiles` documents what each computes. Gradients are in float32,
box means in float64.

Array conventions: N profiles of K samples each, G = K - 4 gradient samples (two lost at each
end to the [1, 2, 1] smoothing and the central difference), colours (N, K, 3) BGR.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from pipevision.vision.edges.band_kernels import Image, distort
from pipevision.vision.edges.rim import rim_onset

_F32 = np.float32
_U = np.uint64
MAX, INNER, OUTER = 0, 1, 2  # the peak `pick_peaks` takes: the largest, innermost, outermost


@numba.njit(cache=True, nogil=True)
def profile_map(
    ends_px: np.ndarray, n_samples: int, width: int, height: int
) -> tuple[np.ndarray, np.ndarray]:
    """(N, K, 2) float32 distorted sample pixels and (N,) bool in-image flags.

    `ends_px` (N, 3, 2) are each profile's first, middle and last samples through the lens
    model [px]; the others are interpolated by the quadratic through them (Lagrange weights
    in the sample index). A profile is in the image when all its samples are.
    """
    n, K = ends_px.shape[0], n_samples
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


@numba.njit(cache=True, nogil=True)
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


@numba.njit(cache=True, nogil=True)
def sample_bilinear(bgr: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """(N, K, 3) uint8 bilinear samples of a C-contiguous (H, W, 3) uint8 image at (N, K, 2) px.

    Interpolated in float32 (along u, then v) and rounded half to even, as `cv2.remap`
    (INTER_LINEAR, float maps) in OpenCV 5, except for ~1.5 ties in a million samples (one grey
    level: OpenCV rounds each step once, a fused multiply-add). A neighbour beyond the last
    row or column counts as 0 (its weight is 0 for samples inside the image); samples outside
    the image are 0.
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


@numba.njit(cache=True, nogil=True)
def _unit_mean(S: np.ndarray, lo: int, hi: int, out: np.ndarray) -> None:
    """The unit-length mean colour of samples lo..hi - 1 from running sums S (K + 1, 3)."""
    n = max(hi - lo, 1)
    for c in range(3):
        out[c] = (S[hi, c] - S[lo, c] if hi > lo else 0.0) / n
    nrm = max(math.sqrt(out[0] ** 2 + out[1] ** 2 + out[2] ** 2), 1e-6)
    for c in range(3):
        out[c] = out[c] / nrm


@numba.njit(cache=True, nogil=True)
def material_mask(vals: np.ndarray, step: float, min_chroma: float) -> np.ndarray:
    """(N, G) bool: the chromaticity either side of each gradient sample differs.

    The mean colours over 1.5-3.5 px before and after gradient sample j (profile index j + 2),
    each normalised to unit length, differ by at least `min_chroma` (Euclidean). The window
    sums are differences of running sums in float64: exact (the float32 samples of one channel
    are multiples of one power of two, far fewer than 2^29 of them); a window's unit mean is
    computed once (the inner window of one sample is the outer one of another).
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
                for c in range(3):  # (scalar copies: a slice assignment costs more here)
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


@numba.njit(cache=True, nogil=True)
def smooth_across(g: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """Each profile's gradient averaged [1, 2, 1] with its valid neighbours' (N, G)."""
    n, G = g.shape
    out = np.empty((n, G), np.float64)
    for i in range(n):
        wi = 1.0 if valid[i] else 0.0
        wl = i > 0 and valid[i - 1]
        wr = i < n - 1 and valid[i + 1]
        den = 2.0 * wi + wl + wr
        for j in range(G):
            num = 2.0 * g[i, j] * wi + (g[i - 1, j] if wl else 0.0) + (g[i + 1, j] if wr else 0.0)
            out[i, j] = num / den if den > 0 else g[i, j]
    return out


@numba.njit(cache=True, nogil=True)
def pick_peaks(
    k: np.ndarray, g: np.ndarray, mode: int, strong: float, nms: int, noise: float,
    allowed: np.ndarray, use_allowed: bool,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:  # fmt: skip
    """Sub-pixel edge position (N,) [px], strength (N,) and validity (N,) on each row of g.

    A peak is a local maximum of g, the largest within `nms` samples either side. Mode MAX
    takes the largest peak; among the peaks at least `strong` times the row's largest and
    `noise` times its median (and `allowed` (N, G), with `use_allowed`), INNER takes the one of
    largest k, OUTER the one of smallest k. The position is the vertex
    of the parabola through the peak and its neighbours.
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
        if mode == MAX:
            top = -1.0
            for j in range(G):
                if peak[j] and row[j] > top:
                    top, best = row[j], j
        else:
            thr = max(strong * gmax, noise * np.median(row))
            rng = range(G - 1, -1, -1) if mode == INNER else range(G)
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


@numba.njit(cache=True, nogil=True)
def profiles(
    im: Image, centres: np.ndarray, normals: np.ndarray, offsets: np.ndarray, k: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Gained colours (N, K, 3), gradients (N, K - 4) and valid (N,) of one pass's profiles.

    Profile i samples centres[i] + (offsets[i] + k) normals[i] (undistorted px; k (K,) evenly
    spaced, two extra samples each end) of the image: its first, middle and last samples
    through the lens, the others by the quadratic through them (`profile_map`). Valid: inside
    the image and clear of its arm mask.
    """
    n, K = centres.shape[0], k.shape[0]
    ends = np.empty((3 * n, 2))
    a0, b0, b1, a2 = k[0], k[(K - 1) // 2], k[K // 2], k[K - 1]
    for i in range(n):
        for c in range(2):
            p, d, s = centres[i, c], normals[i, c], offsets[i]
            ends[3 * i, c] = p + (s + a0) * d
            ends[3 * i + 1, c] = 0.5 * ((p + (s + b0) * d) + (p + (s + b1) * d))
            ends[3 * i + 2, c] = p + (s + a2) * d
    H, W = im.bgr.shape[0], im.bgr.shape[1]
    uv, valid = profile_map(distort(im.lens, ends).reshape((n, 3, 2)), K, W, H)
    if im.has_arm and n > 0:
        valid &= ~rows_touching(im.arm, uv, im.scale)
    vals, g = colour_gradients(sample_bilinear(im.bgr, uv), im.gains, k[1] - k[0])
    return vals, g, valid


@numba.njit(cache=True, nogil=True)
def edge_pass(
    im: Image, centres: np.ndarray, normals: np.ndarray, offsets: np.ndarray, k: np.ndarray,
    min_chroma: float, smooth: bool, rim: float = 0.0, rim_reach_px: float = 0.0,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:  # fmt: skip
    """The strongest material edge of each profile: points (N, 2), strengths (N,), valid (N,).

    The arguments are those of `profiles`; the gradient counts only where `material_mask`
    passes, and with `smooth` each profile's is averaged with its valid neighbours'
    (`smooth_across`: stations along a line) before the largest peak is taken; with `rim` > 0
    an edge on a shaded cylinder's ramp moves to the rim outside it (`rim.rim_onset`).
    """
    n, K = centres.shape[0], k.shape[0]
    vals, g, valid = profiles(im, centres, normals, offsets, k)
    allowed = material_mask(vals, k[1] - k[0], min_chroma)
    gm = np.empty(g.shape, np.float32)  # (a loop: np.where with a scalar is slower here)
    for i in range(n):
        for j in range(g.shape[1]):
            gm[i, j] = g[i, j] if allowed[i, j] else _F32(0.0)
    if smooth and n >= 3:  # (float64 after the smoothing, float32 without)
        gs = smooth_across(gm, valid)
        t, strength, ok = pick_peaks(k[2 : K - 2], gs, MAX, 1.0, 2, 0.0, allowed, False)
        rim_onset(k[2 : K - 2], gs, vals, t, ok, rim, rim_reach_px)
    else:
        t, strength, ok = pick_peaks(k[2 : K - 2], gm, MAX, 1.0, 2, 0.0, allowed, False)
        rim_onset(k[2 : K - 2], gm, vals, t, ok, rim, rim_reach_px)
    pts = np.empty((n, 2))
    for i in range(n):
        for c in range(2):
            pts[i, c] = centres[i, c] + (t[i] + offsets[i]) * normals[i, c]
    return pts, strength, valid & ok
