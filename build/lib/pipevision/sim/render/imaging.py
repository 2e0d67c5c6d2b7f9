"""The camera's side of image formation: blur, vignetting, binning, noise, ADC and gamma.

Forward-scatter blur growing with range, the lens PSF, cos^4 vignetting (applied by the
renderer), shot and read noise (binned pixels hold 4x the charge), 12-bit quantisation and
display gamma.
"""

from __future__ import annotations

import math

import cv2
import numba
import numpy as np

from pipevision.sim.render.conditions import WaterCondition

_F32 = np.float32
_GAMMA_LUT = (255.0 * np.linspace(0.0, 1.0, 4096) ** (1 / 2.2) + 0.5).astype(np.uint8)


def scatter_blur(
    img: np.ndarray, range_m: np.ndarray, cond: WaterCondition, px_scale: float = 1.0
) -> np.ndarray:
    """Gaussian blur whose sigma grows with range (blur_px_per_m * range), then the lens PSF.

    Args:
        img: (H, W, 3) float32 linear radiance.
        range_m: (H, W) range along each pixel's ray [m] (inf where the ray hit nothing).
        cond: the water condition (its sigmas are in full-resolution pixels).
        px_scale: this image's pixels per full-resolution pixel (0.5 when binned 2x2).
    """
    if cond.blur_px_per_m > 0:
        per_m = cond.blur_px_per_m * px_scale
        levels = np.array([0.0, 1.0, 2.0, 4.0, 8.0]) * per_m
        stack = [img] + [cv2.GaussianBlur(img, (0, 0), float(s)) for s in levels[1:]]
        img = _blend_levels(np.stack(stack), np.asarray(range_m, np.float32), per_m, levels)
    if cond.psf_sigma_px > 0:
        img = cv2.GaussianBlur(img, (0, 0), cond.psf_sigma_px * px_scale)
    return img


@numba.njit(cache=True)
def _blend_levels(
    stack: np.ndarray, range_m: np.ndarray, per_m: float, levels: np.ndarray
) -> np.ndarray:
    """Per pixel, the blur levels (K, H, W, 3) interpolated linearly at sigma = per_m * range.

    Rays that hit nothing take the blur of 8 m; beyond the last level the last one is used.
    """
    k_max = levels.shape[0] - 1
    h, w = range_m.shape
    out = np.empty(stack.shape[1:], np.float32)
    for i in range(h):
        for j in range(w):
            r = range_m[i, j]
            sig = per_m * (r if np.isfinite(r) else 8.0)
            k = 0
            while k < k_max - 1 and sig > levels[k + 1]:
                k += 1
            f = (sig - levels[k]) / (levels[k + 1] - levels[k])
            f = min(max(f, 0.0), 1.0)
            for c in range(3):
                out[i, j, c] = (1.0 - f) * stack[k, i, j, c] + f * stack[k + 1, i, j, c]
    return out


def expose(
    img: np.ndarray,
    cond: WaterCondition,
    rng: np.random.Generator,
    gain: np.ndarray,
    binning: int = 1,
) -> np.ndarray:
    """Sensor read-out of a linear RGB radiance image: noise, 12-bit ADC, gamma -> BGR uint8.

    `gain` (H, W) is the exposure times the lens' vignetting per pixel. Shot noise has variance
    I / full_well (binned pixels collect 4x the charge), read noise a constant sigma; values
    are clipped at full scale.
    """
    full_well = cond.full_well_e * (4.0 if binning == 2 else 1.0)
    seed = int(rng.integers(1, 2**63 - 1))
    return _read_out(img, gain, seed, full_well, cond.read_noise, _GAMMA_LUT)


@numba.njit(cache=True)
def _read_out(
    img: np.ndarray,
    gain: np.ndarray,
    seed: int,
    full_well: float,
    read_noise: float,
    lut: np.ndarray,
) -> np.ndarray:
    """Noise, 12-bit ADC and gamma per pixel; RGB float (H, W, 3) -> BGR uint8 (H, W, 3).

    The unit Gaussian per sample is the Irwin-Hall sum of four 16-bit uniforms (one xorshift64*
    step), rescaled to unit variance: within 0.01 of a normal CDF and bounded at 3.46 sigma,
    several times cheaper than an exact normal on 3.7 million samples.
    """
    h, w = img.shape[0], img.shape[1]
    out = np.empty((h, w, 3), np.uint8)
    r2 = read_noise * read_noise
    state = np.uint64(seed)
    scale = math.sqrt(3.0) / 65536.0
    for i in range(h):
        for j in range(w):
            gij = gain[i, j]
            for k in range(3):
                state ^= state >> np.uint64(12)
                state ^= state << np.uint64(25)
                state ^= state >> np.uint64(27)
                b = state * np.uint64(2685821657736338717)
                u = (
                    (b & np.uint64(0xFFFF))
                    + ((b >> np.uint64(16)) & np.uint64(0xFFFF))
                    + ((b >> np.uint64(32)) & np.uint64(0xFFFF))
                    + (b >> np.uint64(48))
                )
                g = (float(u) - 131070.0) * scale
                x = min(max(img[i, j, k] * gij, 0.0), 1.0)
                x += math.sqrt(x / full_well + r2) * g
                q = int(x * 4095.0 + 0.5)
                out[i, j, 2 - k] = lut[min(max(q, 0), 4095)]
    return out
