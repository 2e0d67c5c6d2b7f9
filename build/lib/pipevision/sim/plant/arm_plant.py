"""Arm joints as velocity-loop plants, and the gripper with its motor current.

Each joint is a motor whose speed follows its drive command with a first-order lag,
`tau_m qddot = u - qdot`, closed by the joint's own PI velocity regulator with the reference as
feedforward (the Faulhaber controllers of paper section III-C). References are clipped to the
velocity limits, joints stop at their position limits, and no multibody dynamics is simulated:
the arm's reaction on the vehicle is left to the plant (`Plant.set_arm_coupling`).

The gripper has one closure coordinate (finger angle [rad], 0 = open). Closing, the motor runs at
constant speed drawing a small no-load current; once the fingers meet the pipe (at the contact
angle the mission computes from geometry) the motor keeps winding the compliant cable
transmission, the current rises in proportion, and at the controller's current limit the motor
stalls. The worm gear is not back-drivable, so a stopped gripper holds its grasp with no current.
A rising current is how the mission detects a grasp (paper section III-A). Closing on nothing
also ends in a stall, at the closed end stop: check the angle too.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from pipevision.control.dcl import PIController
from pipevision.errors import ConfigError, ModelError
from pipevision.robot_protocol import RobotLike


@dataclass(frozen=True, eq=False)
class ArmLimits:
    """Joint position and velocity limits of the arm."""

    q_min: np.ndarray  # (n,) lower joint limits [rad]
    q_max: np.ndarray  # (n,) upper joint limits [rad]
    qdot_max: np.ndarray  # (n,) joint speed limits [rad/s], > 0

    def __post_init__(self) -> None:
        """Coerce to float arrays and check shapes and order."""
        q_min, q_max, qd = (
            np.asarray(a, dtype=float).reshape(-1) for a in (self.q_min, self.q_max, self.qdot_max)
        )
        if not q_min.shape == q_max.shape == qd.shape:
            raise ConfigError(
                f"q_min, q_max, qdot_max must have one length, got {q_min.shape}, "
                f"{q_max.shape}, {qd.shape}"
            )
        if np.any(q_min >= q_max) or np.any(qd <= 0):
            raise ConfigError("need q_min < q_max and qdot_max > 0 for every joint")
        object.__setattr__(self, "q_min", q_min)
        object.__setattr__(self, "q_max", q_max)
        object.__setattr__(self, "qdot_max", qd)

    @property
    def n(self) -> int:
        """Number of joints."""
        return int(self.q_min.size)

    @classmethod
    def from_robot(cls, robot: RobotLike) -> ArmLimits:
        """Read `q_min`, `q_max`, `qdot_max` from a robot model (e.g. `pipevision.robot`)."""
        try:
            return cls(robot.q_min, robot.q_max, robot.qdot_max)
        except AttributeError as err:
            raise ModelError(
                f"robot model {type(robot).__name__} lacks q_min, q_max or "
                "qdot_max; pass ArmLimits(q_min, q_max, qdot_max) instead"
            ) from err

    @classmethod
    def load(cls) -> ArmLimits:
        """Limits of the MARIS arm from `pipevision.robot.RobotModel.load()`."""
        try:
            from pipevision.robot import RobotModel
        except ImportError as err:
            raise ModelError(
                "pipevision.robot is not available; pass "
                "ArmLimits(q_min, q_max, qdot_max) explicitly"
            ) from err
        return cls.from_robot(RobotModel.load())


@dataclass(frozen=True)
class ArmPlantConfig:
    """Joint drive dynamics and velocity-loop gains (same for every joint; assumed values)."""

    motor_time_constant_s: float = 0.04  # joint speed lag to the drive command
    kp: float = 1.5  # PI proportional gain [(rad/s)/(rad/s)]
    ki: float = 15.0  # PI integral gain [1/s]
    command_margin: float = 1.2  # drive command saturates at margin * qdot_max

    def __post_init__(self) -> None:
        """Check signs."""
        if self.motor_time_constant_s <= 0 or self.kp < 0 or self.ki < 0:
            raise ConfigError("need motor_time_constant_s > 0 and kp, ki >= 0")
        if self.command_margin < 1.0:
            raise ConfigError(f"command_margin must be >= 1, got {self.command_margin}")


class ArmPlant:
    """Joint positions and velocities driven by PI velocity loops, within the arm's limits."""

    def __init__(
        self,
        limits: ArmLimits,
        config: ArmPlantConfig | None = None,
        q0: Sequence[float] | np.ndarray | None = None,
    ) -> None:
        """Start at rest at `q0` (default: mid-range, clipped into the limits)."""
        self.limits = limits
        self.config = config if config is not None else ArmPlantConfig()
        n = limits.n
        u_lim = self.config.command_margin * limits.qdot_max
        self.pi = PIController(np.full(n, self.config.kp), self.config.ki, -u_lim, u_lim)
        self._alpha_dt = (-1.0, 0.0)
        self.q = np.zeros(n)
        self.qdot = np.zeros(n)
        self.qddot = np.zeros(n)  # mean acceleration over the last step [rad/s^2]
        self.reset(q0)

    def reset(self, q0: Sequence[float] | np.ndarray | None = None) -> None:
        """Place the joints at `q0` (n,) [rad], at rest, with empty integrators."""
        lim = self.limits
        q = 0.5 * (lim.q_min + lim.q_max) if q0 is None else np.asarray(q0, dtype=float)
        if q.shape != (lim.n,):
            raise ConfigError(f"q0 must have shape ({lim.n},), got {q.shape}")
        self.q = np.minimum(np.maximum(q, lim.q_min), lim.q_max)
        self.qdot = np.zeros(lim.n)
        self.qddot = np.zeros(lim.n)
        self.pi.reset()

    def step(self, qdot_ref: np.ndarray, dt: float) -> None:
        """Advance by `dt` [s] tracking the joint velocity reference `qdot_ref` (n,) [rad/s]."""
        lim = self.limits
        if dt != self._alpha_dt[0]:
            self._alpha_dt = (dt, 1.0 - math.exp(-dt / self.config.motor_time_constant_s))
        q, qd, qd_max = self.q, self.qdot, lim.qdot_max
        # the joint controllers clip to the speed limit and refuse to drive into a limit
        hi = qd_max * (q < lim.q_max)
        lo = -qd_max * (q > lim.q_min)
        ref = np.minimum(np.maximum(qdot_ref, lo), hi)
        u = self.pi.update(ref, qd, dt, ref)
        qd_new = qd + self._alpha_dt[1] * (u - qd)
        qd_new = np.minimum(np.maximum(qd_new, -qd_max), qd_max)
        q_new = q + (0.5 * dt) * (qd + qd_new)
        q_lim = np.minimum(np.maximum(q_new, lim.q_min), lim.q_max)
        qd_new = qd_new * (q_lim == q_new)  # a joint that hits its stop stops
        self.qddot = (qd_new - qd) / dt
        self.q, self.qdot = q_lim, qd_new


@dataclass(frozen=True)
class GripperConfig:
    """Gripper closure kinematics and motor current model (assumed values)."""

    closed_angle_rad: float = 1.2  # finger angle at the closed end stop (0 = open)
    speed_rad_s: float = 0.3  # closing and opening speed
    free_current_A: float = 0.25  # no-load current while moving
    stiffness_A_per_rad: float = 25.0  # current rise per rad of motor travel past contact
    stall_current_A: float = 1.5  # the motor controller's current limit
    current_time_constant_s: float = 0.02  # electrical and filtering lag of the reading
    current_noise_A: float = 0.01  # std of the current reading

    def __post_init__(self) -> None:
        """Check ranges."""
        if self.closed_angle_rad <= 0 or self.speed_rad_s <= 0 or self.stiffness_A_per_rad <= 0:
            raise ConfigError("closed_angle_rad, speed_rad_s, stiffness_A_per_rad must be > 0")
        if not 0 <= self.free_current_A < self.stall_current_A:
            raise ConfigError("need 0 <= free_current_A < stall_current_A")


class Gripper:
    """One-coordinate gripper: closing, contact with the pipe, current rise, stall, holding."""

    def __init__(self, config: GripperConfig | None = None, seed: int = 0) -> None:
        """Start open, motor stopped, nothing between the fingers."""
        self.config = config if config is not None else GripperConfig()
        self._rng = np.random.default_rng(seed)
        self.command = 0  # +1 close, -1 open, 0 stop (set by the mission)
        self.contact_angle_rad: float | None = None  # where the fingers meet the pipe, if at all
        self.motor_angle_rad = 0.0  # motor position in finger-angle units (past contact: wound)
        self._current = 0.0
        self.stalled = False

    def reset(self) -> None:
        """Open, stopped, no current, nothing between the fingers."""
        self.command = 0
        self.contact_angle_rad = None
        self.motor_angle_rad = 0.0
        self._current = 0.0
        self.stalled = False

    @property
    def angle_rad(self) -> float:
        """Finger angle [rad]: follows the motor until the fingers meet the pipe."""
        c = self.contact_angle_rad
        return self.motor_angle_rad if c is None else min(self.motor_angle_rad, c)

    @property
    def in_contact(self) -> bool:
        """Whether the fingers press on the pipe."""
        c = self.contact_angle_rad
        return c is not None and self.motor_angle_rad >= c

    @property
    def current_A(self) -> float:
        """Motor current reading [A], with noise."""
        noise = self.config.current_noise_A * float(self._rng.standard_normal())
        return max(0.0, self._current + noise)

    def set_command(self, command: int) -> None:
        """+1 to close, -1 to open, 0 to stop (the gripper then holds its position)."""
        if command not in (-1, 0, 1):
            raise ConfigError(f"gripper command must be -1, 0 or +1, got {command}")
        self.command = command

    def step(self, dt: float) -> None:
        """Advance motor position and current by `dt` [s]."""
        cfg = self.config
        target = 0.0
        self.stalled = False
        if self.command > 0:
            c = self.contact_angle_rad
            wound = 0.0 if c is None else max(0.0, self.motor_angle_rad - c)
            at_stop = self.motor_angle_rad >= cfg.closed_angle_rad
            target = cfg.free_current_A + cfg.stiffness_A_per_rad * wound
            if target >= cfg.stall_current_A or at_stop:
                target, self.stalled = cfg.stall_current_A, True
            else:
                self.motor_angle_rad = min(
                    self.motor_angle_rad + cfg.speed_rad_s * dt, cfg.closed_angle_rad
                )
        elif self.command < 0:
            if self.motor_angle_rad > 0.0:
                target = cfg.free_current_A
                self.motor_angle_rad = max(self.motor_angle_rad - cfg.speed_rad_s * dt, 0.0)
        a = 1.0 - math.exp(-dt / cfg.current_time_constant_s)
        self._current += a * (target - self._current)
