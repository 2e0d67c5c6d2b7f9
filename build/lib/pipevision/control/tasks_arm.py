"""Arm tasks of the grasp action: joint limits, manipulability, end-effector pose, arm shape."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from pipevision.control.tasks import (
    TaskContext,
    TaskOutput,
    arm_selector,
    clip_norm,
    inactive,
    lower_bound,
    upper_bound,
)
from pipevision.control.uvms import N_ARM, N_DOF, UvmsKinematics
from pipevision.transforms import cross3


@dataclass(frozen=True)
class JointLimitsTask:
    """Arm joint limits avoidance: q_min + margin <= q <= q_max - margin, per joint (7 rows).

    Each row is fully active at margin [rad] from its limit and released `width` [rad] further in.
    """

    q_min: np.ndarray  # (7,) [rad]
    q_max: np.ndarray  # (7,) [rad]
    margin: float = 0.05  # [rad] fully active this close to a limit
    width: float = 0.15  # [rad] transition zone of the activation
    gain: float = 1.0  # [1/s]
    name: str = "joint_limits"

    @property
    def dim(self) -> int:
        """Seven joints."""
        return N_ARM

    def evaluate(self, kin: UvmsKinematics, ctx: TaskContext) -> TaskOutput:
        """Rows [I 0]; the active side of each joint gives its activation and reference."""
        q = kin.q_arm
        a_lo, x_lo = lower_bound(q, self.q_min + self.margin, self.width, self.gain)
        a_hi, x_hi = upper_bound(q, self.q_max - self.margin, self.width, self.gain)
        low = a_lo >= a_hi
        return TaskOutput(
            self.name, q, arm_selector(), np.where(low, x_lo, x_hi), np.where(low, a_lo, a_hi)
        )


def manipulability(J_arm: np.ndarray) -> float:
    """Manipulability mu = sqrt(det(J J^T)) of a (6, 7) arm Jacobian."""
    return float(np.sqrt(max(np.linalg.det(J_arm @ J_arm.T), 0.0)))


def manipulability_gradient(J_arm: np.ndarray) -> tuple[float, np.ndarray]:
    """Manipulability mu and its gradient d mu / d q (7,) from a geometric arm Jacobian.

    d mu / d q_i = mu trace(dJ/dq_i J^+). For a serial chain of revolute joints and J = [v_j; w_j]
    with world-aligned rows at the end-effector, column j of dJ/dq_i is [w_i x v_j; w_i x w_j]
    for j >= i and [w_j x v_i; 0] for j < i (Haviland & Corke 2021). With P = (J^+)^T the trace
    is w_i . sum_{j >= i} (v_j x P_v,j + w_j x P_w,j) + v_i . sum_{j < i} (P_v,j x w_j): two
    cumulative sums. mu does not depend on the vehicle pose: a change of reference point or of
    axes multiplies J J^T by matrices of determinant 1.
    """
    U, s, Vt = np.linalg.svd(J_arm, full_matrices=False)
    mu = float(np.prod(s))  # = sqrt(det(J J^T))
    s_inv = np.divide(1.0, s, out=np.zeros_like(s), where=s > 1e-12 * max(s[0], 1e-300))
    P = (U * s_inv) @ Vt  # (J^+)^T, (6, 7)
    v, w = J_arm[:3].T, J_arm[3:].T  # (7, 3): joint j's columns
    pv, pw = P[:3].T, P[3:].T
    after = cross3(v, pv) + cross3(w, pw)  # summed over j >= i
    before = cross3(pv, w)  # summed over j < i
    S = np.cumsum(after[::-1], axis=0)[::-1]
    T = np.cumsum(before, axis=0) - before
    return mu, mu * (np.sum(w * S, axis=1) + np.sum(v * T, axis=1))


@dataclass(frozen=True)
class ManipulabilityTask:
    """Arm manipulability mu >= mu_min (one row, Jacobian [d mu / d q, 0])."""

    mu_min: float = 0.02  # fully active at and below this
    width: float = 0.02  # released at mu_min + width
    gain: float = 1.0  # [1/s]
    frame: str = "ee"
    name: str = "manipulability"

    @property
    def dim(self) -> int:
        """One scalar."""
        return 1

    def evaluate(self, kin: UvmsKinematics, ctx: TaskContext) -> TaskOutput:
        """Mu of the arm part of the end-effector Jacobian and its analytic gradient."""
        mu, grad = manipulability_gradient(kin.J(self.frame)[:, :N_ARM])
        a, xdot = lower_bound(mu, self.mu_min, self.width, self.gain)
        J = np.zeros((1, N_DOF))
        J[0, :N_ARM] = grad
        return TaskOutput(self.name, np.array([mu]), J, xdot.reshape(1), a.reshape(1))


@dataclass(frozen=True)
class ArmShapeTask:
    """Arm preferred shape: q -> q_pref (an equality on all 7 joints; rows [I 0])."""

    q_pref: np.ndarray  # (7,) preferred joint angles [rad]
    gain: float = 0.5  # [1/s]
    qdot_max: float = 0.2  # cap on the norm of the reference [rad/s]
    name: str = "arm_shape"

    @property
    def dim(self) -> int:
        """Seven joints."""
        return N_ARM

    def evaluate(self, kin: UvmsKinematics, ctx: TaskContext) -> TaskOutput:
        """Reference gain (q_pref - q), norm capped."""
        xdot = clip_norm(self.gain * (self.q_pref - kin.q_arm), self.qdot_max)
        return TaskOutput(self.name, kin.q_arm, arm_selector(), xdot, np.ones(N_ARM))


@dataclass(frozen=True)
class EndEffectorPositionTask:
    """End-effector linear position: the `ee` origin onto that of ctx.T_world_grasp (3 rows)."""

    gain: float = 0.5  # [1/s]
    v_max: float = 0.1  # cap on the reference speed [m/s]
    frame: str = "ee"
    name: str = "ee_position"

    @property
    def dim(self) -> int:
        """Three coordinates."""
        return 3

    def evaluate(self, kin: UvmsKinematics, ctx: TaskContext) -> TaskOutput:
        """X = p_world_ee (3,) [m], J the linear rows of the frame Jacobian."""
        if ctx.T_world_grasp is None:
            return inactive(self.name, 3)
        p = kin.T(self.frame)[:3, 3]
        xdot = clip_norm(self.gain * (ctx.T_world_grasp[:3, 3] - p), self.v_max)
        return TaskOutput(self.name, p.copy(), kin.J(self.frame)[:3], xdot, np.ones(3))


@dataclass(frozen=True)
class EndEffectorOrientationTask:
    """End-effector angular position: the `ee` axes onto those of ctx.T_world_grasp (3 rows).

    x is the misalignment vector rho (axis times angle, world axes) with R_goal = exp(rho) R_ee;
    J gives the angular velocity of `ee` (which is d rho / dt, negated, at rho = 0).
    """

    gain: float = 0.5  # [1/s]
    w_max: float = 0.2  # cap on the reference angular speed [rad/s]
    frame: str = "ee"
    name: str = "ee_orientation"

    @property
    def dim(self) -> int:
        """Three angular components."""
        return 3

    def evaluate(self, kin: UvmsKinematics, ctx: TaskContext) -> TaskOutput:
        """Reference angular velocity gain * rho, norm capped, along the geodesic to the goal."""
        if ctx.T_world_grasp is None:
            return inactive(self.name, 3)
        R = kin.T(self.frame)[:3, :3]
        rho = pin.log3(ctx.T_world_grasp[:3, :3] @ R.T)
        xdot = clip_norm(self.gain * rho, self.w_max)
        return TaskOutput(self.name, rho, kin.J(self.frame)[3:], xdot, np.ones(3))
