"""The covariance of what a pipe's contours determine without gravity (docs/pose.md).

Without gravity the roll about the axis is unobservable, so `T_cam_pipe` and its (6, 6) are
null; the axis (4 DOF) and, with a terminal, the end along it (1 DOF) are still measured. Two
forms are published, both in `cam`:

- `cov_axis` (6, 6): of [axis_point (3) [m]; axis_dir (3) [unit]], the published point and
  direction. Rank 4 without an end (the point may slide along the axis, the direction keeps
  unit length); rank 5 with one (the point is mid-pipe: its along-axis variance is the end's).
- `cov_observable` (5, 5), or (4, 4) without an end, with `observable_basis` B = [b1, b2]
  (2, 3) rows, orthonormal, both orthogonal to `axis_dir`, b1 x b2 = axis_dir:
  [b1 . dp, b2 . dp [m], b1 . dd, b2 . dd [rad], axis_dir . dE [m]], dp the error of the
  axis line where it passes `axis_point` (across the axis), dd that of `axis_dir`, dE that of
  `end_point`. The rotation vector of the direction error is d x dd: (-b2 . dd, b1 . dd).
"""

from __future__ import annotations

import numpy as np

from pipevision.vision.pose.axis_basis import perpendicular_basis
from pipevision.vision.pose.cylinder import Axis
from pipevision.vision.pose.pipe_frame import EndPoint, along_axis


def axis_point_covariance(
    axis: Axis, end: EndPoint | None, point: np.ndarray, length_m: float
) -> tuple[np.ndarray, np.ndarray]:
    """(published direction (3,), (6, 6) cov of [point; direction]) in `cam` (`cov_axis`).

    With an end, `point` is mid-pipe (L/2 from the end along its direction into the pipe).
    """
    if end is not None:
        _, x, cov = along_axis(axis, end, 0.5 * length_m)
        return x, cov
    s = float((np.asarray(point, float) - axis.point) @ axis.direction)
    J = np.eye(6)
    J[:3, 3:] = s * np.eye(3)
    cov = J @ axis.cov @ J.T
    return axis.direction.copy(), 0.5 * (cov + cov.T)


def observable_covariance(
    direction: np.ndarray, cov_axis: np.ndarray, with_end: bool
) -> tuple[np.ndarray, np.ndarray]:
    """(B (2, 3) rows, covariance (5, 5) with the end or (4, 4) without) of the module's order."""
    B = perpendicular_basis(np.asarray(direction, float))
    M = np.zeros((5, 6))
    M[0:2, :3] = B.T
    M[2:4, 3:] = B.T
    M[4, :3] = direction
    if not with_end:
        M = M[:4]
    C = M @ cov_axis @ M.T
    return B.T.copy(), 0.5 * (C + C.T)
