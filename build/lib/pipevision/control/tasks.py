"""Control tasks: what each one returns, what they read, and the shared inequality machinery.

A task (paper III-B3..5) has a variable x(c), a Jacobian J with x_dot = J y_dot, a feedback
reference rate x_dot_ref and an internal activation a_i(x) in [0, 1] (1: the objective must be
pursued, 0: it is satisfied and the task must not constrain the system). Equality objectives have
a_i = 1; an inequality x >= x_min is fully active at x_min and released at x_min + width, with a
reference driving x towards x_min + width (eq. 6), and the mirror for x <= x_max.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from pipevision.control.icat import decreasing_bell, increasing_bell
from pipevision.control.uvms import N_ARM, N_DOF, N_VEHICLE, UvmsKinematics


@dataclass(frozen=True)
class TaskContext:
    """Goals and measurements the tasks read besides the kinematics (world: NED, z down).

    A goal left at None makes the tasks that need it inactive (a_i = 0): no pipe, no grasp task.
    """

    v_measured: np.ndarray = field(default_factory=lambda: np.zeros(N_VEHICLE))
    """(6,) measured vehicle velocity [linear m/s; angular rad/s] in the vehicle frame."""
    T_world_grasp: np.ndarray | None = None  # (4, 4) end-effector goal pose
    p_world_target: np.ndarray | None = None  # (3,) point to keep centred in `cam` [m]
    p_world_vehicle_goal: np.ndarray | None = None  # (3,) vehicle position goal [m]
    heading_goal: float | None = None  # vehicle yaw goal [rad]
    floor_z: float | None = None  # world z of the sea floor [m] (NED: positive down)


@dataclass(frozen=True)
class TaskOutput:
    """One task evaluated at one configuration: the rows it adds to its priority level."""

    name: str
    x: np.ndarray  # (m,) task variable (for logs and finite-difference checks)
    J: np.ndarray  # (m, 13) Jacobian, x_dot = J y_dot, y_dot = [q_dot; v]
    xdot: np.ndarray  # (m,) reference rate
    a: np.ndarray  # (m,) internal activation a_i(x) in [0, 1]

    @property
    def dim(self) -> int:
        """Number of scalar objectives m."""
        return int(self.a.shape[0])


class Task(Protocol):
    """A control task: a name, a dimension, and its evaluation at given kinematics and goals."""

    @property
    def name(self) -> str:
        """Unique name of the task in a hierarchy."""
        ...

    @property
    def dim(self) -> int:
        """Number of scalar objectives m."""
        ...

    def evaluate(self, kin: UvmsKinematics, ctx: TaskContext) -> TaskOutput:
        """Variable, Jacobian, reference rate and internal activation at `kin`."""
        ...


def lower_bound(
    x: np.ndarray | float, x_min: np.ndarray | float, width: np.ndarray | float, gain: float
) -> tuple[np.ndarray, np.ndarray]:
    """Activation and reference of the objective x >= x_min (active below x_min + width).

    Returns:
        (a, x_dot_ref): a = 1 at x <= x_min falling to 0 at x_min + width (a bell), and
        x_dot_ref = gain (x_min + width - x), towards where the task releases.
    """
    x = np.asarray(x, dtype=float)
    x_min = np.asarray(x_min, dtype=float)
    return np.atleast_1d(decreasing_bell(x, x_min, x_min + width)), gain * (x_min + width - x)


def upper_bound(
    x: np.ndarray | float, x_max: np.ndarray | float, width: np.ndarray | float, gain: float
) -> tuple[np.ndarray, np.ndarray]:
    """Activation and reference of the objective x <= x_max (active above x_max - width)."""
    x = np.asarray(x, dtype=float)
    x_max = np.asarray(x_max, dtype=float)
    return np.atleast_1d(increasing_bell(x, x_max - width, x_max)), gain * (x_max - width - x)


def clip_norm(v: np.ndarray, v_max: float) -> np.ndarray:
    """Scale v down so that its Euclidean norm is at most v_max (a reference-rate cap)."""
    norm = float(np.linalg.norm(v))
    return v if norm <= v_max else v * (v_max / norm)


def inactive(name: str, dim: int) -> TaskOutput:
    """The output of a task whose goal is unknown: zero activation (it changes nothing)."""
    z = np.zeros(dim)
    return TaskOutput(name, z, np.zeros((dim, N_DOF)), z, z)


def vehicle_selector() -> np.ndarray:
    """(6, 13) Jacobian [0_{6x7} I_6] of the vehicle velocity inside y_dot."""
    J = np.zeros((N_VEHICLE, N_DOF))
    J[:, N_ARM:] = np.eye(N_VEHICLE)
    return J


def arm_selector() -> np.ndarray:
    """(7, 13) Jacobian [I_7 0_{7x6}] of the joint rates inside y_dot."""
    J = np.zeros((N_ARM, N_DOF))
    J[:, :N_ARM] = np.eye(N_ARM)
    return J
