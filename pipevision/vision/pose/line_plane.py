"""A fitted line's back-projected plane in `cam` and its normal's covariance, in one call.

The pipeline asks, of each of a pair's lines (4 limbs and ~4 terminals per tracked frame), for
its plane (`cylinder.plane_from_line`, and `cylinder.transform_plane` for the right camera)
and for its normal's covariance (`plane_noise.line_plane_cov`): ~8 us of numpy calls each, for
a few dozen floating-point operations. `line_plane` runs both compiled (~3 us per line) with
the same arithmetic and the same order of operations (`K^T l` and `R n` as matrix products),
so the results are those of the two functions to the last bit; tests/test_line_plane.py checks
that on seeded random lines, intrinsics and rig poses.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from pipevision.errors import DegenerateGeometry
from pipevision.vision.edges.types import Line2D
from pipevision.vision.pose.plane_noise import _line_args, _line_plane_cov

_NO_PARAMS = np.zeros(6)  # (the covariance's settings when it is not asked for)


class CameraPlanes:
    """One camera's intrinsics and pose in `cam`, as `line_plane` takes them.

    Args:
        K: (3, 3) the camera's intrinsic matrix [px].
        T_cam_camX: (4, 4) its pose in `cam` (None: the left camera, `cam` itself).
    """

    def __init__(self, K: np.ndarray, T_cam_camX: np.ndarray | None = None) -> None:
        self.K = np.ascontiguousarray(K, dtype=float).reshape(3, 3)
        self.moved = T_cam_camX is not None
        T = np.eye(4) if T_cam_camX is None else np.asarray(T_cam_camX, float)
        self.R = np.ascontiguousarray(T[:3, :3])  # (3, 3) its orientation in `cam`
        self.centre = np.ascontiguousarray(T[:3, 3])  # (3,) its centre in `cam` [m]


def line_plane(
    line: Line2D, cam: CameraPlanes, params: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray | None]:
    """The (4,) plane [n; d] in `cam` of a line of camera `cam`, and its normal's covariance.

    Args:
        line: the fitted line (`Line2D`, the camera's undistorted pixels), the pipe on its
            positive side.
        cam: the camera (`CameraPlanes`).
        params: (6,) the line noise's settings (`plane_noise.noise_params`); None: no
            covariance.

    Returns:
        (plane, cov): `plane_from_line(line.line, K, T_cam_camX)` and the (3, 3)
        `line_plane_cov(line, K, params, R_cam_camX)` [rad^2] (None without `params`).
    """
    with_cov = params is not None
    plane, cov, norm = _plane_cov(
        *_line_args(line), _NO_PARAMS if params is None else params, cam.K, cam.R,
        cam.centre, cam.moved, with_cov,
    )  # fmt: skip
    if norm == 0:
        raise DegenerateGeometry(f"K^T l is zero for line {line.line!r}: K is singular")
    return plane, cov if with_cov else None


@njit(cache=True, nogil=True)
def _plane_cov(
    pts: np.ndarray, line: np.ndarray, n_points: int, rms_px: float, ends: np.ndarray,
    contrast: float, params: np.ndarray, K: np.ndarray, R: np.ndarray, t: np.ndarray,
    moved: bool, with_cov: bool,
) -> tuple[np.ndarray, np.ndarray, float]:  # fmt: skip
    """(plane (4,), normal covariance (3, 3) or zeros, |K^T l|) of `line_plane`."""
    plane = np.zeros(4)
    n = K.T @ line
    norm = np.sqrt(n @ n)
    if norm == 0:
        return plane, np.zeros((3, 3)), norm
    n = n / norm
    if moved:  # transform_plane: R n, 0 - (R n) . t
        n = R @ n
        plane[3] = 0.0 - n @ t
    plane[:3] = n
    if not with_cov:
        return plane, np.zeros((3, 3)), norm
    cov = _line_plane_cov(pts, line, n_points, rms_px, ends, contrast, params, K, R)
    return plane, cov, norm
