"""Albedo of textured surfaces, box-filtered over each pixel's footprint (analytic anti-aliasing).

Scalar numba functions, called per ray by the shading kernel (`pipevision.sim.render.shading`).
A pixel's footprint is taken as a box of side w = range / fx on the surface (foreshortening is
left to the lens PSF); the albedo is the mean over that box.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from pipevision.sim.render.scene import Board, Floor


def floor_params(floor: Floor) -> np.ndarray:
    """(14,) float64 parameters of the floor texture, as `floor_albedo` reads them."""
    return np.array(
        [
            floor.tile_m,
            floor.grout_m,
            math.cos(floor.tile_yaw_rad),
            math.sin(floor.tile_yaw_rad),
            0.0 if floor.kind == "tiles" else 1.0,
            *floor.tile_rgb,
            *floor.grout_rgb,
            *floor.sand_rgb,
        ]
    )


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
    value = 0.9 + 0.2 * _hash01(int(math.floor(x / cell)), int(math.floor(y / cell)))
    v = value * (1.0 + 0.06 * math.sin(2 * math.pi * (0.8 * x + 0.6 * y) / 0.09))
    return fp[11] * v, fp[12] * v, fp[13] * v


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
