"""Geometry of signed image lines: direction, upper/lower order, angles, crossings.

Lines are homogeneous (a, b, c), a^2 + b^2 = 1, in the UNDISTORTED pixel frame of a camera's
K, signed so that the pipe lies on their positive side (`pipevision.vision.edges.types`).
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt


def terminal_point(terminal: npt.ArrayLike, axis_line: npt.ArrayLike) -> np.ndarray:
    """(2,) pixel where a terminal line crosses the axis line (both homogeneous (3,))."""
    x = np.cross(np.asarray(terminal, float).reshape(3), np.asarray(axis_line, float).reshape(3))
    if abs(x[2]) < 1e-12:
        raise ValueError("terminal and axis lines are parallel")
    return x[:2] / x[2]


def line_direction(line: npt.ArrayLike) -> np.ndarray:
    """(2,) unit direction (b, -a) of a line (a, b, c): the pipe is on its right on screen."""
    a, b = np.asarray(line, dtype=float).reshape(3)[:2]
    n = np.hypot(a, b)
    return np.array([b, -a]) / n


def canonical_axis_direction(t: npt.ArrayLike) -> np.ndarray:
    """(2,) unit image direction t flipped so that t_u > 0 (or t_u == 0 and t_v > 0)."""
    v = np.asarray(t, dtype=float).reshape(2)
    v = v / np.linalg.norm(v)
    return np.array(canonical_sign(float(v[0]), float(v[1])))


def canonical_sign(tx: float, ty: float) -> tuple[float, float]:
    """(tx, ty) or its negation, the one with tx > 0 (or tx == 0 and ty > 0); any scale.

    The sign rule of `canonical_axis_direction` on scalars (numpy's per-call cost would
    dominate the few 2-vectors of a tracked frame).
    """
    return (-tx, -ty) if tx < 0 or (tx == 0 and ty < 0) else (tx, ty)


def split_upper_lower(l1: npt.ArrayLike, l2: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """Order two signed limb lines as (upper, lower).

    With the pipe's image direction t oriented left to right (`canonical_axis_direction`) and
    m = (-t_v, t_u) its normal (pointing down the screen for a horizontal pipe), the upper limb
    is the one whose normal (a, b), pointing into the pipe, has (a, b) @ m > 0: for a horizontal
    pipe, the limb with the smaller v. For a vertical pipe (t = (0, 1), m = (-1, 0)) it is the
    right-hand limb.
    """
    l1 = np.asarray(l1, dtype=float).reshape(3)
    l2 = np.asarray(l2, dtype=float).reshape(3)
    a1, b1, a2, b2 = float(l1[0]), float(l1[1]), float(l2[0]), float(l2[1])
    # both normals point into the pipe (nearly opposite): t along their difference, canonical
    tx, ty = canonical_sign(b1 - b2, a2 - a1)
    return (l1, l2) if a1 * -ty + b1 * tx > 0 else (l2, l1)  # (a1, b1) @ m, m = (-t_v, t_u)


def angle_between_lines_deg(l1: npt.ArrayLike, l2: npt.ArrayLike) -> float:
    """Unsigned angle [deg] between the directions of two lines (0-90)."""
    a1, b1 = (float(x) for x in np.asarray(l1, dtype=float).reshape(3)[:2])
    a2, b2 = (float(x) for x in np.asarray(l2, dtype=float).reshape(3)[:2])
    c = abs(a1 * a2 + b1 * b2) / (math.hypot(a1, b1) * math.hypot(a2, b2))
    return math.degrees(math.acos(min(max(c, 0.0), 1.0)))  # scalars: numpy's per-call cost
