"""True image lines of a cylinder: its two limbs, its axis and its end-cap terminal lines.

All lines are homogeneous (a, b, c), a^2 + b^2 = 1, in the UNDISTORTED pixel frame of a
camera with intrinsics K: a pixel x = K @ (X / Z) of a camera-frame point X lies on l when
l @ (x, y, 1) = 0, and K^T l is the normal of the plane through the camera centre that
projects onto l (`pipevision.camera.back_project_line(l, K @ [I | 0])`). Lines are signed so
that the pipe lies on their positive side.

The geometry, for a camera at the origin and an axis (p, d), |d| = 1, radius r:

- A plane through the origin tangent to the (infinite) cylinder contains d, and the axis is at
  distance r from it: n @ d = 0, n @ p = r (pipe on the positive side). With D = |p_perp|, the
  distance of the axis from the camera centre, n = (r / D) e1 +- sqrt(1 - r^2 / D^2) e2,
  e1 = p_perp / D, e2 = d x e1. The image line is l ~ K^-T n.
- The end cap's rim (circle of radius r about the end point e, normal d) projects to an
  ellipse; the pipe's outline at that end is its outer half. A terminal line is a tangent of
  that ellipse at its outermost point along the pipe, so its plane K^T l is tangent to the rim
  circle: the end point then lies at distance r * sqrt(1 - (n @ d)^2) from that plane, which is
  what the 3D stage solves for e. Here it is the image of the rim tangent at e + s r w with
  direction u = d x e / |d x e| (across the cap, perpendicular to the view), w = d x u, s the
  sign that puts the point outermost in the image.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from pipevision.camera import line_distance, normalize_line
from pipevision.errors import ArgumentError, DegenerateGeometry
from pipevision.transforms import cross3
from pipevision.vision.edges.types import angle_between_lines_deg, split_upper_lower


def _unit(v: np.ndarray, what: str) -> np.ndarray:
    n = float(np.linalg.norm(v))
    if not n > 0:
        raise ArgumentError(f"{what} must be a non-zero vector, got {v}")
    return v / n


def limb_planes(axis_point: npt.ArrayLike, axis_dir: npt.ArrayLike, radius: float) -> np.ndarray:
    """(2, 3) unit normals n of the planes through the camera centre tangent to a cylinder.

    Args:
        axis_point: (3,) a point on the axis in the camera frame [m].
        axis_dir: (3,) axis direction (need not be unit).
        radius: cylinder radius [m].

    Returns:
        (2, 3) normals with n @ axis_dir = 0 and n @ axis_point = radius (the pipe on the
        positive side of the plane n @ X = 0).

    Raises:
        DegenerateGeometry: the camera centre is inside the cylinder (no tangent plane exists).
    """
    p = np.asarray(axis_point, dtype=float).reshape(3)
    d = _unit(np.asarray(axis_dir, dtype=float).reshape(3), "axis_dir")
    p_perp = p - (p @ d) * d
    D = float(np.linalg.norm(p_perp))
    if not D > radius:
        raise DegenerateGeometry(
            f"camera centre is {D:.4f} m from the axis, inside the cylinder of radius {radius} m"
        )
    e1 = p_perp / D
    e2 = cross3(d, e1)
    c, s = radius / D, np.sqrt(1.0 - (radius / D) ** 2)
    return np.array([c * e1 + s * e2, c * e1 - s * e2])


def plane_to_line(K: npt.ArrayLike, n: npt.ArrayLike) -> np.ndarray:
    """The undistorted image line l = K^-T n (normalised) of a plane n @ X = 0 through the centre.

    The line's positive side is the image of the plane's positive side (points in front).
    """
    K = np.asarray(K, dtype=float)
    n = np.asarray(n, dtype=float).reshape(3)
    if K[1, 0] == 0 and K[2, 0] == 0 and K[2, 1] == 0 and K[2, 2] == 1:
        # a camera's K is upper triangular: K^T l = n by forward substitution
        l0 = n[0] / K[0, 0]
        l1 = (n[1] - K[0, 1] * l0) / K[1, 1]
        return normalize_line(np.array([l0, l1, n[2] - K[0, 2] * l0 - K[1, 2] * l1]))
    return normalize_line(np.linalg.solve(K.T, n))


def true_limb_lines(
    K: npt.ArrayLike, axis_point: npt.ArrayLike, axis_dir: npt.ArrayLike, radius: float
) -> np.ndarray:
    """(2, 3) limb lines (upper, lower) of a cylinder seen by a camera with intrinsics K.

    Args:
        K: (3, 3) intrinsics of the camera (undistorted pixel frame).
        axis_point: (3,) a point on the axis in this camera's frame [m].
        axis_dir: (3,) axis direction in this camera's frame.
        radius: [m].

    Returns:
        (2, 3) lines signed with the pipe on the positive side, ordered as `split_upper_lower`.
    """
    n = limb_planes(axis_point, axis_dir, radius)
    l1, l2 = plane_to_line(K, n[0]), plane_to_line(K, n[1])
    upper, lower = split_upper_lower(l1, l2)
    return np.array([upper, lower])


def true_axis_line(
    K: npt.ArrayLike, axis_point: npt.ArrayLike, axis_dir: npt.ArrayLike
) -> np.ndarray:
    """(3,) image of the cylinder axis (sign arbitrary) in the undistorted pixel frame."""
    p = np.asarray(axis_point, dtype=float).reshape(3)
    d = np.asarray(axis_dir, dtype=float).reshape(3)
    return plane_to_line(K, _unit(cross3(p, d), "axis_point x axis_dir"))


def true_terminal_line(
    K: npt.ArrayLike, end_point: npt.ArrayLike, axis_dir_out: npt.ArrayLike, radius: float
) -> np.ndarray:
    """(3,) terminal line of a pipe end: the outer tangent of the end cap's image.

    Args:
        K: (3, 3) intrinsics.
        end_point: (3,) end-cap centre e in this camera's frame [m], in front of the camera.
        axis_dir_out: (3,) axis direction pointing out of the pipe at this end.
        radius: [m].

    Returns:
        (3,) line (a, b, c), a^2 + b^2 = 1, with the pipe on its positive side; its plane
        K^T l is tangent to the rim circle (module docstring).
    """
    K = np.asarray(K, dtype=float)
    e = np.asarray(end_point, dtype=float).reshape(3)
    d = _unit(np.asarray(axis_dir_out, dtype=float).reshape(3), "axis_dir_out")
    u = _unit(cross3(d, e), "axis_dir_out x end_point (the axis points at the camera)")
    w = cross3(d, u)

    def proj(X: np.ndarray) -> np.ndarray:
        x = K @ X
        return x[:2] / x[2]

    out_img = proj(e + 1e-3 * d) - proj(e)
    best = max((1.0, -1.0), key=lambda s: float((proj(e + s * radius * w) - proj(e)) @ out_img))
    X1 = e + best * radius * w
    line = plane_to_line(K, cross3(X1, u))
    inside = proj(e - 2.0 * radius * d)
    if line_distance(line, inside)[0] < 0:
        line = -line
    return line


def axis_in_camera(
    T_camx_cam: npt.ArrayLike, axis_point_cam: npt.ArrayLike, axis_dir_cam: npt.ArrayLike
) -> tuple[np.ndarray, np.ndarray]:
    """An axis (point (3,) [m], direction (3,)) given in `cam`, expressed in camera x's frame."""
    T = np.asarray(T_camx_cam, dtype=float)
    p = T[:3, :3] @ np.asarray(axis_point_cam, dtype=float).reshape(3) + T[:3, 3]
    return p, T[:3, :3] @ np.asarray(axis_dir_cam, dtype=float).reshape(3)


def line_errors(
    line: npt.ArrayLike, endpoints: npt.ArrayLike, true_line: npt.ArrayLike
) -> tuple[float, float]:
    """Angle [deg] and distance [px] of a detected line segment from the true line.

    The distance is that of the segment's midpoint from the true line, so the two errors
    are separate: the offset of the line where it was seen, and its direction.
    """
    mid = np.asarray(endpoints, dtype=float).reshape(2, 2).mean(axis=0)
    dist = abs(float(line_distance(normalize_line(true_line), mid)[0]))
    return angle_between_lines_deg(line, true_line), dist
