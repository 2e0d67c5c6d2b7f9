"""The lens distortion, compiled: one model for the numpy camera code and the edge kernels.

`distort_point` maps one undistorted normalised point (x/z, y/z) to its distorted one, OpenCV
conventions: radial-tangential (plumb_bob D = (k1, k2, p1, p2, k3), rational_polynomial D =
(k1, k2, p1, p2, k3, k4, k5, k6)) or equidistant (cv2.fisheye, D = (k1, k2, k3, k4) on
theta = atan(r)). `pipevision.lens.distort` (every camera's `distort` and `project`) and the
edge kernels (`pipevision.vision.edges.band_kernels.distort`, on pixels) both call it, so the
two cannot drift apart. nan stays nan.
"""

from __future__ import annotations

import math

import numba
import numpy as np


@numba.njit(cache=True, nogil=True)
def coefficients(D: np.ndarray) -> tuple[float, float, float, float, float, float, float, float]:
    """The 8 coefficients `distort_point` takes, from (4,), (5,) or (8,) D (missing ones 0).

    Radial-tangential: (k1, k2, p1, p2, k3, k4, k5, k6); equidistant: (k1, k2, k3, k4, 0, ...).
    Read once per call of a loop over points, not once per point.
    """
    k3 = D[4] if D.size > 4 else 0.0
    if D.size == 8:
        return D[0], D[1], D[2], D[3], k3, D[5], D[6], D[7]
    return D[0], D[1], D[2], D[3], k3, 0.0, 0.0, 0.0


@numba.njit(cache=True, nogil=True, inline="always")
def distort_point(
    c: tuple[float, float, float, float, float, float, float, float],
    fisheye: bool,
    x: float,
    y: float,
) -> tuple[float, float]:
    """Distorted normalised coordinates (xd, yd) of one undistorted point (x, y).

    Args:
        c: the lens's `coefficients(D)`.
        fisheye: D is the equidistant model's.
        x: undistorted normalised column coordinate x/z.
        y: undistorted normalised row coordinate y/z.
    """
    k1, k2, p1, p2, k3, k4, k5, k6 = c  # (equidistant: its k1..k4 in k1, k2, p1, p2)
    if fisheye:
        r = math.hypot(x, y)
        th = math.atan(r)
        t2 = th * th
        theta_d = th * (1.0 + t2 * (k1 + t2 * (k2 + t2 * (p1 + t2 * p2))))
        g = theta_d / r if r > 1e-15 else 1.0  # theta_d / r -> 1 at the centre
        return x * g, y * g
    r2 = x * x + y * y
    num = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
    den = 1.0 + r2 * (k4 + r2 * (k5 + r2 * k6))
    g = num / den
    xd = x * g + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x)
    yd = y * g + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y
    return xd, yd


@numba.njit(cache=True, nogil=True)
def distort_points(D: np.ndarray, fisheye: bool, xy: np.ndarray) -> np.ndarray:
    """(N, 2) distorted normalised coordinates of (N, 2) undistorted ones (`distort_point`)."""
    c = coefficients(D)
    out = np.empty((xy.shape[0], 2))
    for i in range(xy.shape[0]):
        out[i, 0], out[i, 1] = distort_point(c, fisheye, xy[i, 0], xy[i, 1])
    return out
