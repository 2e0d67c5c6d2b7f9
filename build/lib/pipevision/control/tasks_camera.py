"""Perception tasks of the grasp action: camera centering and elbow-camera occlusion avoidance.

Both look at a world-fixed target point (the pipe centre, ctx.p_world_target) from the `cam`
frame (OpenCV optical axes: x right, y down, z forward), which is fixed on the vehicle.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipevision.control.icat import increasing_bell
from pipevision.control.tasks import TaskContext, TaskOutput, inactive, lower_bound
from pipevision.control.uvms import N_DOF, UvmsKinematics
from pipevision.transforms import cross3, skew

#: Centre of the T-shaped cross-bar of the elbow link, in `arm_link_3` [m] (docs/robot.md).
ELBOW_POINT = np.array([-0.075, 0.0, 0.07])


def target_in_camera(kin: UvmsKinematics, p_world: np.ndarray, cam: str = "cam") -> tuple:
    """Target in the camera frame and its Jacobian: (p_cam (3,) [m], J (3, 13)).

    For a world-fixed point, d/dt p_cam = R^T (skew(p - o) J_omega - J_v) y_dot, with (R, o)
    the camera pose in world and [J_v; J_omega] the camera's Jacobian.
    """
    T = kin.T(cam)
    R, o = T[:3, :3], T[:3, 3]
    J = kin.J(cam)
    d = p_world - o
    return R.T @ d, R.T @ (skew(d) @ J[3:] - J[:3])


@dataclass(frozen=True)
class CameraCenteringTask:
    """Camera centering: the target's normalized image coordinates u = (x/z, y/z) near 0.

    Per coordinate an inequality |u_i| <= u_outer: released inside u_inner, fully active from
    u_outer; the reference -gain u drives the target to the image centre. Inactive while the
    target is behind the camera (z < z_min) or unknown.
    """

    u_inner: float = 0.03  # released within this (about 1.7 deg off the optical axis)
    u_outer: float = 0.12  # fully active beyond this
    gain: float = 0.5  # [1/s]
    z_min: float = 0.1  # [m]
    cam: str = "cam"
    name: str = "camera_centering"

    @property
    def dim(self) -> int:
        """Two image coordinates."""
        return 2

    def evaluate(self, kin: UvmsKinematics, ctx: TaskContext) -> TaskOutput:
        """X = (x/z, y/z); J from the derivative of the perspective division."""
        if ctx.p_world_target is None:
            return inactive(self.name, 2)
        p, Jp = target_in_camera(kin, np.asarray(ctx.p_world_target, float), self.cam)
        if p[2] < self.z_min:
            return inactive(self.name, 2)
        u = p[:2] / p[2]
        D = np.array([[1.0, 0.0, -u[0]], [0.0, 1.0, -u[1]]]) / p[2]  # d u / d p_cam
        a = increasing_bell(np.abs(u), self.u_inner, self.u_outer)
        return TaskOutput(self.name, u, D @ Jp, -self.gain * u, a)


@dataclass(frozen=True)
class ElbowOcclusionTask:
    """Elbow-camera occlusion avoidance: the elbow seen at least angle_min away from the target.

    x = angle at the camera centre between the elbow point and the target [rad], x >= angle_min.
    """

    angle_min: float = 0.35  # [rad] fully active at and below this (about 20 deg)
    width: float = 0.15  # [rad] released at angle_min + width
    gain: float = 0.5  # [1/s]
    elbow_frame: str = "arm_link_3"
    elbow_point: tuple[float, float, float] = tuple(ELBOW_POINT)  # in elbow_frame [m]
    cam: str = "cam"
    name: str = "occlusion"

    @property
    def dim(self) -> int:
        """One angle."""
        return 1

    def evaluate(self, kin: UvmsKinematics, ctx: TaskContext) -> TaskOutput:
        """Theta = angle(e - o, t - o); d theta from those of the two unit vectors."""
        if ctx.p_world_target is None:
            return inactive(self.name, 1)
        pe = np.asarray(self.elbow_point, dtype=float)
        o = kin.T(self.cam)[:3, 3]
        Jo = kin.J(self.cam)[:3]
        ea = kin.point(self.elbow_frame, pe) - o
        tb = np.asarray(ctx.p_world_target, dtype=float) - o
        na, nb = float(np.sqrt(ea @ ea)), float(np.sqrt(tb @ tb))
        ua, ub = ea / na, tb / nb
        cos_t = float(np.clip(ua @ ub, -1.0, 1.0))
        n = cross3(ua, ub)
        sin_t = float(np.sqrt(n @ n))
        theta = float(np.arctan2(sin_t, cos_t))
        J = np.zeros((1, N_DOF))
        if sin_t > 1e-9:  # on the line of sight the direction to move away is undefined
            g_a = -(ub - cos_t * ua) / (na * sin_t)  # d theta / d ea
            g_b = -(ua - cos_t * ub) / (nb * sin_t)  # d theta / d tb
            J[0] = g_a @ (kin.point_jacobian(self.elbow_frame, pe) - Jo) - g_b @ Jo
        a, xdot = lower_bound(theta, self.angle_min, self.width, self.gain)
        return TaskOutput(self.name, np.array([theta]), J, xdot.reshape(1), a.reshape(1))
