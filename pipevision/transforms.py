"""Rigid transforms as (4, 4) numpy arrays: build, invert, check, rotate.

`T_a_b` is the pose of frame `b` in frame `a`; it maps `b` coordinates into `a`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike

from pipevision.errors import DegenerateGeometry, TransformError


def make_T(R: ArrayLike, t: ArrayLike) -> np.ndarray:
    """Build a (4, 4) homogeneous transform from a (3, 3) rotation and a (3,) translation [m]."""
    T = np.eye(4)
    T[:3, :3] = np.asarray(R, dtype=float)
    T[:3, 3] = np.asarray(t, dtype=float).reshape(3)
    return T


def invert_T(T: np.ndarray) -> np.ndarray:
    """Invert a rigid transform: `invert_T(T_a_b)` is `T_b_a`."""
    R = T[:3, :3]
    Ti = np.eye(4)
    Ti[:3, :3] = R.T
    Ti[:3, 3] = -R.T @ T[:3, 3]
    return Ti


def transform_points(T_a_b: np.ndarray, P_b: ArrayLike) -> np.ndarray:
    """Map (N, 3) points from frame b into frame a."""
    P_b = np.asarray(P_b, dtype=float)
    return P_b @ T_a_b[:3, :3].T + T_a_b[:3, 3]


def check_T(T: ArrayLike, name: str = "T", tol: float = 1e-6) -> np.ndarray:
    """T as a float (4, 4) array; TransformError (a ValueError) if it is not a rigid transform."""
    T = np.asarray(T, dtype=float)
    if T.shape != (4, 4):
        raise TransformError(f"{name} must be a (4, 4) transform, got shape {T.shape}")
    R = T[:3, :3]
    if not np.allclose(R.T @ R, np.eye(3), atol=tol) or np.linalg.det(R) < 0:
        raise TransformError(f"{name} rotation part is not orthonormal and right-handed")
    if not np.allclose(T[3], [0, 0, 0, 1], atol=tol):
        raise TransformError(f"{name} last row must be [0, 0, 0, 1], got {T[3]}")
    return T


def _rotvec_matrix(rotvec: list[float]) -> np.ndarray:
    # scipy.spatial.transform is imported on first use: `pipevision detect` needs none of it,
    # and it costs about as much start-up time as the detection itself
    from scipy.spatial.transform import Rotation

    return Rotation.from_rotvec(rotvec).as_matrix()


def rot_x(angle: float) -> np.ndarray:
    """(3, 3) rotation about x by `angle` [rad]."""
    return _rotvec_matrix([angle, 0.0, 0.0])


def rot_y(angle: float) -> np.ndarray:
    """(3, 3) rotation about y by `angle` [rad]."""
    return _rotvec_matrix([0.0, angle, 0.0])


def rot_z(angle: float) -> np.ndarray:
    """(3, 3) rotation about z by `angle` [rad]."""
    return _rotvec_matrix([0.0, 0.0, angle])


def cross3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross product of (..., 3) arrays (np.cross costs some 20 us even on two 3-vectors)."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack((a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0), axis=-1)


def skew(v: ArrayLike) -> np.ndarray:
    """Cross-product matrix S (3, 3) of a (3,) vector a: S @ b == cross(a, b)."""
    x, y, z = np.asarray(v, dtype=float).reshape(3)
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def wrap_pi(angle: float | np.ndarray) -> float | np.ndarray:
    """Angle(s) [rad] wrapped into (-pi, pi]: pi stays pi, -pi becomes pi.

    One convention for every angle difference (heading errors, image-line angles): the
    interval is closed at +pi, so a signed line at theta = +-pi has one (theta, rho).
    """
    return np.pi - np.mod(np.pi - angle, 2.0 * np.pi)


def rotation_angle(R_a: np.ndarray, R_b: np.ndarray) -> float:
    """Angle [rad] of the relative rotation between two (3, 3) rotations."""
    c = (np.trace(R_a.T @ R_b) - 1.0) / 2.0
    return float(np.arccos(np.clip(c, -1.0, 1.0)))


def frame_from_axis_and_gravity(d: ArrayLike, g: ArrayLike) -> np.ndarray:
    """(3, 3) right-handed rotation with x along `d` and z along gravity made orthogonal to `d`.

    Args:
        d: (3,) axis direction (need not be unit).
        g: (3,) gravity direction in the same frame; must not be parallel to `d`.

    Returns:
        R whose columns are the frame's x, y, z axes expressed in the input frame.
    """
    x = np.asarray(d, dtype=float)
    x = x / np.linalg.norm(x)
    g = np.asarray(g, dtype=float)
    z = g - (g @ x) * x
    nz = np.linalg.norm(z)
    if nz < 1e-9:
        raise DegenerateGeometry(
            "gravity is parallel to the axis: the roll about the axis is undefined"
        )
    z = z / nz
    y = np.cross(z, x)
    return np.column_stack([x, y, z])


def R_from_quat_wxyz(q: Sequence[float]) -> list[float]:
    """Row-major 9 entries of the rotation of a unit quaternion (w, x, y, z).

    (R_ned_body of the simulated vehicle's attitude; R_odom_child of a bag's Odometry.)
    """
    w, x, y, z = q
    xx, yy, zz = x * x, y * y, z * z
    xy, xz, yz, wx, wy, wz = x * y, x * z, y * z, w * x, w * y, w * z
    return [1 - 2 * (yy + zz), 2 * (xy - wz), 2 * (xz + wy),
            2 * (xy + wz), 1 - 2 * (xx + zz), 2 * (yz - wx),
            2 * (xz - wy), 2 * (yz + wx), 1 - 2 * (xx + yy)]  # fmt: skip


def quat_wxyz_from_rpy(rpy: Sequence[float] | np.ndarray) -> list[float]:
    """Unit quaternion (w, x, y, z) of ZYX Euler angles roll, pitch, yaw [rad]."""
    cr, sr = math.cos(0.5 * rpy[0]), math.sin(0.5 * rpy[0])
    cp, sp = math.cos(0.5 * rpy[1]), math.sin(0.5 * rpy[1])
    cy, sy = math.cos(0.5 * rpy[2]), math.sin(0.5 * rpy[2])
    return [cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy]  # fmt: skip


def rpy_from_quat_wxyz(q: Sequence[float]) -> list[float]:
    """ZYX Euler angles roll, pitch, yaw [rad] of a unit quaternion (w, x, y, z)."""
    r = R_from_quat_wxyz(q)
    return [math.atan2(r[7], r[8]), -math.asin(max(-1.0, min(1.0, r[6]))), math.atan2(r[3], r[0])]


def R_from_rpy(rpy: Sequence[float] | np.ndarray) -> np.ndarray:
    """(3, 3) rotation of fixed-axis roll, pitch, yaw [rad]: R = Rz(yaw) Ry(pitch) Rx(roll).

    (scipy's `Rotation.from_euler("xyz", rpy).as_matrix()`, without importing scipy.)
    """
    return np.array(R_from_quat_wxyz(quat_wxyz_from_rpy(rpy))).reshape(3, 3)


def quat_xyzw(R: ArrayLike) -> np.ndarray:
    """The unit quaternion (x, y, z, w), w >= 0, of a rotation matrix (ROS's order).

    Shepperd's method from the largest of the four diagonal sums (stable everywhere; as
    scipy's `Rotation.from_matrix(R).as_quat(canonical=True)` for a rotation matrix, ~50x
    cheaper per call).
    """
    m = np.asarray(R, float).reshape(3, 3)
    t = m[0, 0] + m[1, 1] + m[2, 2]
    k = int(np.argmax([m[0, 0], m[1, 1], m[2, 2], t]))
    if k == 3:
        q = np.array([m[2, 1] - m[1, 2], m[0, 2] - m[2, 0], m[1, 0] - m[0, 1], 1.0 + t])
    else:
        i, j, h = k, (k + 1) % 3, (k + 2) % 3
        q = np.empty(4)
        q[i] = 1.0 + m[i, i] - m[j, j] - m[h, h]
        q[j] = m[j, i] + m[i, j]
        q[h] = m[h, i] + m[i, h]
        q[3] = m[h, j] - m[j, h]
    q /= np.sqrt(q @ q)
    return -q if q[3] < 0 else q
