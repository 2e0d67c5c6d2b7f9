"""An axis's local parametrisation: the basis normal to its direction, and covariances in it.

theta = [beta (2), alpha (2)] moves the axis point by B beta and its direction by B alpha, with
B = `perpendicular_basis(u)`; `axis_covariance` turns a (4, 4) covariance of theta into that of
[point; direction], and `canonical_direction` gives the direction its sign convention.
"""

from __future__ import annotations

import numpy as np


def axis_covariance(
    cov_theta: np.ndarray, p: np.ndarray, u: np.ndarray, B: np.ndarray, ref: np.ndarray
) -> np.ndarray:
    """(6, 6) covariance of [point; direction] from that (4, 4) of theta = [beta, alpha].

    theta moves the point by B beta and the direction by B alpha (B = perpendicular_basis(u));
    the foot point closest to `ref` slides along u as u turns: dp = B beta + ((ref-p).B alpha) u.
    """
    J_out = np.zeros((6, 4))
    J_out[:3, :2] = B
    J_out[:3, 2:] = np.outer(u, (ref - p) @ B)
    J_out[3:, 2:] = B
    return J_out @ cov_theta @ J_out.T


def canonical_direction(u: np.ndarray, cov: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The direction with its largest |component| made positive, and the covariance to match."""
    if u[np.argmax(np.abs(u))] >= 0:
        return u, cov
    cov = cov.copy()
    cov[3:, :3] *= -1
    cov[:3, 3:] *= -1
    return -u, cov


def perpendicular_basis(u: np.ndarray) -> np.ndarray:
    """(3, 2) orthonormal basis [b1, b2] of the plane orthogonal to a unit u, b1 x b2 = u."""
    x, y, z = u
    # b1 = u x e_i for the axis e_i least aligned with u (np.cross is slow on 3-vectors).
    i = int(np.argmin(np.abs(u)))
    b1 = (
        np.array([0.0, z, -y])
        if i == 0
        else np.array([-z, 0.0, x])
        if i == 1
        else np.array([y, -x, 0.0])
    )
    b1 /= np.sqrt(b1 @ b1)
    b2 = np.array([y * b1[2] - z * b1[1], z * b1[0] - x * b1[2], x * b1[1] - y * b1[0]])
    return np.column_stack([b1, b2])
