"""The terminal crossing's arithmetic, compiled: `pipe_frame.end_point` and `along_axis`.

A tracked pair crosses the axis with ~4 terminal planes and propagates the axis covariance to
the published points ~4 times; in numpy each is ~20 small array operations (~40 us), here one
call (~3 us). `pipe_frame` keeps the argument checks and the dataclasses; the arithmetic is
the one its docstrings give, tested against finite differences in tests/test_pipe_frame.py.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True, nogil=True)
def crossing_jacobian(u: np.ndarray, m: np.ndarray, s: float) -> np.ndarray:
    """(3, 6) Jacobian of the crossing p + s u (s = -(m . p + delta) / m . u) w.r.t. [p; u]."""
    mu = m @ u
    J = np.zeros((3, 6))
    for i in range(3):
        for j in range(3):
            a = (1.0 if i == j else 0.0) - u[i] * m[j] / mu
            J[i, j] = a
            J[i, 3 + j] = s * a
    return J


@njit(cache=True, nogil=True)
def end_crossing(
    plane: np.ndarray, c0: np.ndarray, p: np.ndarray, u: np.ndarray, radius: float,
    cov6: np.ndarray, normal_cov: np.ndarray, use_normal_cov: bool, sigma_rad: float,
    max_incidence_rad: float, rim_correction: bool,
) -> tuple[bool, np.ndarray, np.ndarray, np.ndarray, float, float, np.ndarray]:  # fmt: skip
    """(ok, cap centre E, crossing X, direction x into the pipe, incidence, var_plane, cov).

    `plane` is normalised (unit normal m, offset delta); ok False when the incidence exceeds
    `max_incidence_rad` (the other values are then zeros).
    """
    m, delta = plane[:3], plane[3]
    cu = m @ u
    incidence = math.acos(min(abs(cu), 1.0))
    if incidence > max_incidence_rad:
        z = np.zeros(3)
        return False, z, z, z, incidence, 0.0, np.zeros((3, 3))
    s = -(m @ p + delta) / cu
    X = p + s * u
    x = u.copy() if cu > 0 else -u
    E = X + radius * math.tan(incidence) * x if rim_correction else X.copy()
    J = crossing_jacobian(u, m, s)
    a = X - c0
    if use_normal_cov:  # ds = -(dm . (X - c0)) / (m . u) for a turn dm about the pivot c0
        var_plane = (a @ normal_cov @ a) / cu**2
    else:
        am = a @ m
        var_plane = sigma_rad**2 * ((a @ a) - am * am) / cu**2
    cov = J @ cov6 @ J.T
    for i in range(3):
        for j in range(3):
            cov[i, j] += var_plane * u[i] * u[j]
    return True, E, X, x, incidence, var_plane, cov


@njit(cache=True, nogil=True)
def along_cov(
    p: np.ndarray, u: np.ndarray, m: np.ndarray, crossing: np.ndarray, sign: float, h: float,
    cov6: np.ndarray, var_terminal: float,
) -> np.ndarray:  # fmt: skip
    """(6, 6) covariance of [point h from the end; direction into the pipe] (`along_axis`)."""
    J = np.zeros((6, 6))
    J[:3] = crossing_jacobian(u, m, (crossing - p) @ u)
    for i in range(3):
        J[i, 3 + i] += h * sign
        J[3 + i, 3 + i] = sign
    cov = J @ cov6 @ J.T
    for i in range(3):
        for j in range(3):
            cov[i, j] += var_terminal * u[i] * u[j]
    return 0.5 * (cov + cov.T)
