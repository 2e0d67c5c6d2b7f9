"""Vehicle tasks: underactuation (III-B8), horizontal attitude, altitude, position, heading, motion.

The vehicle velocity v = [linear; angular] sits in the last 6 entries of y_dot, in the vehicle
frame; `world` is NED (z down), so the vehicle is level when its z axis is the world's.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipevision.control.tasks import (
    TaskContext,
    TaskOutput,
    clip_norm,
    inactive,
    lower_bound,
    upper_bound,
    vehicle_selector,
)
from pipevision.control.uvms import N_ARM, N_DOF, N_VEHICLE, UvmsKinematics
from pipevision.transforms import wrap_pi

_E3 = np.array([0.0, 0.0, 1.0])


@dataclass(frozen=True)
class UnderactuationTask:
    """Non-actuated vehicle DOFs take their measured velocity (placed at the top priority).

    J = [0_{6x7} I_6], reference ctx.v_measured, activation 1 on the non-actuated DOFs, 0 on the
    others. TPIK 2 uses it with every DOF "non-actuated": the arm then adapts to the vehicle's
    measured velocity.
    """

    non_actuated: tuple[bool, ...] = (False, False, False, True, True, False)  # roll, pitch
    name: str = "underactuation"

    @property
    def dim(self) -> int:
        """Six vehicle DOFs."""
        return N_VEHICLE

    def evaluate(self, kin: UvmsKinematics, ctx: TaskContext) -> TaskOutput:
        """Non-reactive: the measured velocity is the reference."""
        v = np.asarray(ctx.v_measured, dtype=float)
        a = np.asarray(self.non_actuated, dtype=float)
        return TaskOutput(self.name, v, vehicle_selector(), v, a)


@dataclass(frozen=True)
class VehicleMotionTask:
    """Minimum vehicle motion: v -> 0 (non-reactive, always active; 6 rows [0 I])."""

    name: str = "vehicle_motion"

    @property
    def dim(self) -> int:
        """Six vehicle DOFs."""
        return N_VEHICLE

    def evaluate(self, kin: UvmsKinematics, ctx: TaskContext) -> TaskOutput:
        """Zero reference velocity."""
        z = np.zeros(N_VEHICLE)
        return TaskOutput(self.name, z, vehicle_selector(), z, np.ones(N_VEHICLE))


@dataclass(frozen=True)
class HorizontalAttitudeTask:
    """Horizontal attitude: tilt angle between the vehicle z axis and the vertical <= angle_max."""

    angle_max: float = 0.1  # [rad] fully active from here
    width: float = 0.08  # [rad] released below angle_max - width
    gain: float = 0.5  # [1/s]
    name: str = "horizontal_attitude"

    @property
    def dim(self) -> int:
        """One angle."""
        return 1

    def evaluate(self, kin: UvmsKinematics, ctx: TaskContext) -> TaskOutput:
        """Theta = acos(z_v . e3); d theta / dt = -n . omega_world, n = (z_v x e3) / sin theta."""
        z_v = kin.T_world_vehicle[:3, 2]
        axis = np.array([z_v[1], -z_v[0], 0.0])  # z_v x e3
        sin_t = float(np.hypot(z_v[0], z_v[1]))
        theta = float(np.arctan2(sin_t, float(z_v @ _E3)))
        J = np.zeros((1, N_DOF))
        if sin_t > 1e-9:
            J[0] = -(axis / sin_t) @ kin.J("vehicle")[3:]
        a, xdot = upper_bound(theta, self.angle_max, self.width, self.gain)
        return TaskOutput(self.name, np.array([theta]), J, xdot.reshape(1), a.reshape(1))


@dataclass(frozen=True)
class AltitudeTask:
    """Altitude above the floor (ctx.floor_z - z_vehicle, NED) >= altitude_min."""

    altitude_min: float = 1.0  # [m] fully active at and below this
    width: float = 0.3  # [m] released at altitude_min + width
    gain: float = 0.5  # [1/s]
    name: str = "altitude"

    @property
    def dim(self) -> int:
        """One distance."""
        return 1

    def evaluate(self, kin: UvmsKinematics, ctx: TaskContext) -> TaskOutput:
        """H = floor_z - z; d h / dt = -e3 . (world velocity of the vehicle origin)."""
        if ctx.floor_z is None:
            return inactive(self.name, 1)
        h = float(ctx.floor_z - kin.T_world_vehicle[2, 3])
        a, xdot = lower_bound(h, self.altitude_min, self.width, self.gain)
        J = -kin.J("vehicle")[2:3]
        return TaskOutput(self.name, np.array([h]), J, xdot.reshape(1), a.reshape(1))


@dataclass(frozen=True)
class VehiclePositionTask:
    """Vehicle position: the vehicle origin onto ctx.p_world_vehicle_goal (3 rows, world axes)."""

    gain: float = 0.3  # [1/s]
    v_max: float = 0.2  # cap on the reference speed [m/s]
    name: str = "vehicle_position"

    @property
    def dim(self) -> int:
        """Three coordinates."""
        return 3

    def evaluate(self, kin: UvmsKinematics, ctx: TaskContext) -> TaskOutput:
        """X = p_world_vehicle; J = R [I 0] on the vehicle DOFs."""
        if ctx.p_world_vehicle_goal is None:
            return inactive(self.name, 3)
        p = kin.T_world_vehicle[:3, 3]
        xdot = clip_norm(self.gain * (np.asarray(ctx.p_world_vehicle_goal) - p), self.v_max)
        return TaskOutput(self.name, p.copy(), kin.J("vehicle")[:3], xdot, np.ones(3))


def heading(R_world_vehicle: np.ndarray) -> float:
    """Yaw [rad] of the ZYX (yaw-pitch-roll) Euler angles of a vehicle orientation."""
    return float(np.arctan2(R_world_vehicle[1, 0], R_world_vehicle[0, 0]))


@dataclass(frozen=True)
class VehicleHeadingTask:
    """Vehicle heading: yaw -> ctx.heading_goal (1 row)."""

    gain: float = 0.3  # [1/s]
    r_max: float = 0.15  # cap on the reference yaw rate [rad/s]
    name: str = "vehicle_heading"

    @property
    def dim(self) -> int:
        """One angle."""
        return 1

    def evaluate(self, kin: UvmsKinematics, ctx: TaskContext) -> TaskOutput:
        """psi_dot = (sin(phi) q + cos(phi) r) / cos(theta) from the body rates (p, q, r)."""
        if ctx.heading_goal is None:
            return inactive(self.name, 1)
        R = kin.T_world_vehicle[:3, :3]
        psi = heading(R)
        cos_theta = float(np.hypot(R[0, 0], R[1, 0]))
        phi = float(np.arctan2(R[2, 1], R[2, 2]))
        J = np.zeros((1, N_DOF))
        J[0, N_ARM + 4] = np.sin(phi) / cos_theta
        J[0, N_ARM + 5] = np.cos(phi) / cos_theta
        err = float(wrap_pi(ctx.heading_goal - psi))
        xdot = np.clip(self.gain * err, -self.r_max, self.r_max)
        return TaskOutput(self.name, np.array([psi]), J, np.array([xdot]), np.ones(1))
