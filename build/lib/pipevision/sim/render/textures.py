"""Albedo of textured surfaces, box-filtered over each pixel's footprint (analytic anti-aliasing).

Scalar numba functions, called per ray by the shading kernel (`pipevision.sim.render.shading`).
A pixel's footprint is taken as a box of side w = range / fx on the surface (foreshortening is
left to the lens PSF); the albedo is the mean over that box.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from pipevision.sim.render.materials import FADE_RGB, FOULING_RGB
from pipevision.sim.render.scene import FLOOR_KINDS, Board, Floor, Pipe

_UP_WORLD = np.array([0.0, 0.0, -1.0])  # NED


def floor_params(floor: Floor) -> np.ndarray:
    """(16,) float64 parameters of the floor texture, as `floor_albedo` reads them."""
    return np.array(
        [
            floor.tile_m,
            floor.grout_m,
            math.cos(floor.tile_yaw_rad),
            math.sin(floor.tile_yaw_rad),
            float(FLOOR_KINDS.index(floor.kind)),  # 0 tiles, 1 sand, 2 ripples
            *floor.tile_rgb,
            *floor.grout_rgb,
            *floor.sand_rgb,
            floor.ripple_m,
            floor.ripple_height_m,
        ]
    )


def pipe_params(pipes: tuple[Pipe, ...]) -> np.ndarray:
    """(P, 16) float64 per pipe, as `pipe_albedo` and the gloss term of `shading.shade` read them.

    Columns: centre (3), unit axis (3), unit "up" normal e1 (3; the texture's seam faces the
    floor), radius, fade, fouling, specular, shininess, pattern seed, plain (1: matte, no texture).
    """
    out = np.zeros((len(pipes), 16))
    for i, pipe in enumerate(pipes):
        a = pipe.direction_world
        e1 = _UP_WORLD - (_UP_WORLD @ a) * a
        n = float(np.linalg.norm(e1))
        if n < 1e-6:  # a vertical pipe: any horizontal direction is perpendicular
            e1, n = np.array([1.0, 0.0, 0.0]), 1.0
        e1 = e1 / n
        m = pipe.material
        out[i, :3], out[i, 3:6], out[i, 6:9] = pipe.center_world, a, e1
        out[i, 9:15] = pipe.radius_m, m.fade, m.fouling, m.specular, m.shininess, m.pattern_seed
        out[i, 15] = 1.0 if m.plain else 0.0
    return out


def board_params(board: Board, T_board_world: np.ndarray) -> np.ndarray:
    """(15,) float64 parameters of one board: T_board_world's top 3 rows, square, cols, rows."""
    return np.concatenate([T_board_world[:3, :4].ravel(), [board.square_m, board.cols, board.rows]])


@numba.njit(cache=True, fastmath=True, inline="always")
def _grout_cover(x: float, w: float, pitch: float, grout: float) -> tuple[float, float]:
    """Grout coverage of the footprint [x - w/2, x + w/2], and the index of the tile holding x.

    Grout lines have width `grout` and are centred on multiples of `pitch`; w + grout < pitch.
    """
    k = math.floor(x / pitch + 0.5)  # nearest grout line
    dist = x - k * pitch  # signed distance to it
    lo = max(dist - w / 2, -grout / 2)
    hi = min(dist + w / 2, grout / 2)
    tile = k if dist >= 0 else k - 1
    return max(hi - lo, 0.0) / w, tile


@numba.njit(cache=True, inline="always")
def _hash01(i: int, j: int) -> float:
    """Deterministic pseudo-random value in [0, 1) per integer cell (i, j)."""
    h = ((i * 73856093) ^ (j * 19349663)) & 0xFFFFFFFF
    h = ((h ^ (h >> 13)) * 1274126177) & 0xFFFFFFFF
    return ((h ^ (h >> 16)) & 0xFFFF) / 65536.0


@numba.njit(cache=True, fastmath=True, inline="always")
def floor_albedo(x_w: float, y_w: float, w: float, fp: np.ndarray) -> tuple[float, float, float]:
    """RGB albedo of the floor point (x_w, y_w) [m] seen with a footprint w [m]."""
    tile, grout, c, s = fp[0], fp[1], fp[2], fp[3]
    x = c * x_w + s * y_w
    y = -s * x_w + c * y_w
    w = max(w, 1e-5)
    if fp[4] == 0.0:
        w = min(w, 0.5 * tile)  # beyond this the pixel averages whole tiles anyway
        gx, ix = _grout_cover(x, w, tile, grout)
        gy, iy = _grout_cover(y, w, tile, grout)
        g = 1.0 - (1.0 - gx) * (1.0 - gy)
        shade = (0.94 + 0.12 * _hash01(int(ix), int(iy))) * (1.0 - g)
        return fp[5] * shade + fp[8] * g, fp[6] * shade + fp[9] * g, fp[7] * shade + fp[10] * g
    cell = 0.05
    if fp[4] == 2.0:  # ripples: the relief is in `ripple_normal`; troughs hold darker debris
        phase, _, _ = _ripple_phase(x, y, fp[14])
        v = (0.9 + 0.2 * _value_noise(x / cell, y / cell, 0)) * (1.0 - 0.05 * math.sin(phase))
        return fp[11] * v, fp[12] * v, fp[13] * v
    value = 0.9 + 0.2 * _hash01(int(math.floor(x / cell)), int(math.floor(y / cell)))
    v = value * (1.0 + 0.06 * math.sin(2 * math.pi * (0.8 * x + 0.6 * y) / 0.09))
    return fp[11] * v, fp[12] * v, fp[13] * v


@numba.njit(cache=True, fastmath=True, inline="always")
def _ripple_phase(x: float, y: float, lam: float) -> tuple[float, float, float]:
    """Phase of the ripples at (x, y) in the ripple frame, and its derivatives d/dx, d/dy."""
    k = 2 * math.pi / lam
    w1, w2 = 2 * math.pi / 0.8, 2 * math.pi / 0.31  # sinuous crests: a slow warp along them
    warp = 0.04 * math.sin(w1 * y) + 0.015 * math.sin(w2 * y + 1.3)
    dwarp = 0.04 * w1 * math.cos(w1 * y) + 0.015 * w2 * math.cos(w2 * y + 1.3)
    return k * (x + warp), k, k * dwarp


@numba.njit(cache=True, fastmath=True, inline="always")
def ripple_normal(x_w: float, y_w: float, w: float, fp: np.ndarray) -> tuple[float, float, float]:
    """Unit upward normal (NED) of the rippled floor at (x_w, y_w) [m], footprint w [m].

    Height h = A sin(phase) above the plane; the slope is damped by 1 / (1 + (2 w / lambda)^2)
    where a pixel spans a good part of a wavelength (the box filter of a sine, roughly).
    """
    c, s = fp[2], fp[3]
    x = c * x_w + s * y_w
    y = -s * x_w + c * y_w
    lam, amp = fp[14], fp[15]
    phase, dpx, dpy = _ripple_phase(x, y, lam)
    damp = 1.0 / (1.0 + (2.0 * w / lam) ** 2)
    g = amp * math.cos(phase) * damp
    hx, hy = g * dpx, g * dpy  # height gradient in the ripple frame
    gx, gy = c * hx - s * hy, s * hx + c * hy  # ... in `world`
    n = math.sqrt(gx * gx + gy * gy + 1.0)
    return -gx / n, -gy / n, -1.0 / n


@numba.njit(cache=True, fastmath=True, inline="always")
def _value_noise(x: float, y: float, seed: int) -> float:
    """Smooth value noise in [0, 1): cell values bilinearly blended with a smoothstep."""
    i, j = math.floor(x), math.floor(y)
    fx, fy = x - i, y - j
    fx, fy = fx * fx * (3 - 2 * fx), fy * fy * (3 - 2 * fy)
    ii, jj = int(i) + 7919 * seed, int(j)
    a = _hash01(ii, jj) * (1 - fx) + _hash01(ii + 1, jj) * fx
    b = _hash01(ii, jj + 1) * (1 - fx) + _hash01(ii + 1, jj + 1) * fx
    return a * (1 - fy) + b * fy


@numba.njit(cache=True, fastmath=True, inline="always")
def pipe_albedo(
    px: float, py: float, pz: float, pp: np.ndarray, rgb: np.ndarray
) -> tuple[float, float, float]:
    """RGB albedo of a textured pipe at the world point (px, py, pz) [m], its row pp of pipe_params.

    Surface coordinates: s along the axis, arc = radius x angle from the top. Faded paint mixes
    the albedo toward FADE_RGB by fade x 0.25 (kept patches) to fade x 1.25 (chalked ones, at most
    1), with soft edges between; fouling covers the
    patches where a noise field exceeds 1 - fouling (soft edges, speckled growth).
    """
    rx, ry, rz = px - pp[0], py - pp[1], pz - pp[2]
    s = rx * pp[3] + ry * pp[4] + rz * pp[5]
    e2x = pp[4] * pp[8] - pp[5] * pp[7]
    e2y = pp[5] * pp[6] - pp[3] * pp[8]
    e2z = pp[3] * pp[7] - pp[4] * pp[6]
    arc = pp[9] * math.atan2(rx * e2x + ry * e2y + rz * e2z, rx * pp[6] + ry * pp[7] + rz * pp[8])
    seed = int(pp[14])
    a0, a1, a2 = rgb[0], rgb[1], rgb[2]
    if pp[10] > 0.0:
        n = 0.65 * _value_noise(s / 0.07, arc / 0.07, seed) + 0.35 * _value_noise(
            s / 0.02, arc / 0.02, seed + 1
        )
        t = min(max((n - 0.5) / 0.16 + 0.5, 0.0), 1.0)  # patches: 0 (kept) to 1 (chalked)
        f = min(pp[10] * (0.25 + t), 1.0)
        a0 = (1 - f) * a0 + f * FADE_RGB[0]
        a1 = (1 - f) * a1 + f * FADE_RGB[1]
        a2 = (1 - f) * a2 + f * FADE_RGB[2]
    if pp[11] > 0.0:
        n = 0.7 * _value_noise(s / 0.05, arc / 0.05, seed + 2) + 0.3 * _value_noise(
            s / 0.015, arc / 0.015, seed + 3
        )
        thr = 0.78 - 0.56 * pp[11]  # the noise is mostly within 0.22-0.78
        g = min(max((n - thr) / 0.04 + 0.5, 0.0), 1.0)
        speck = 0.75 + 0.5 * _hash01(int(math.floor(s / 0.006)), int(math.floor(arc / 0.006)))
        a0 = (1 - g) * a0 + g * FOULING_RGB[0] * speck
        a1 = (1 - g) * a1 + g * FOULING_RGB[1] * speck
        a2 = (1 - g) * a2 + g * FOULING_RGB[2] * speck
    return a0, a1, a2


@numba.njit(cache=True, fastmath=True, inline="always")
def _filtered_square(x: float, w: float, s: float) -> float:
    """Box-filtered square wave (+1 on [0, s), -1 on [s, 2s), period 2s) over width w."""
    a = x - w / 2
    b = x + w / 2
    ta = abs(a - math.floor(a / (2 * s)) * 2 * s - s)
    tb = abs(b - math.floor(b / (2 * s)) * 2 * s - s)
    return (ta - tb) / w


@numba.njit(cache=True, fastmath=True, inline="always")
def board_albedo(x: float, y: float, w: float, s: float, cols: float, rows: float) -> float:
    """Grey albedo of the point (x, y) [m] on a checkerboard's face, box-filtered over w [m].

    Square (0, 0), spanning [-s, 0) x [-s, 0), is black; the border outside the squares is white.
    """
    black, white = 0.05, 0.85
    if x < -s or x > cols * s or y < -s or y > rows * s:
        return white
    w = max(w, 1e-5)
    black_frac = 0.5 + 0.5 * _filtered_square(x + s, w, s) * _filtered_square(y + s, w, s)
    return black + (white - black) * (1.0 - black_frac)
