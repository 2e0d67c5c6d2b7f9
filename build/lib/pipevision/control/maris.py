"""The MARIS mission's unified task hierarchy and its survey, grasp and transport actions.

Unified priority order (highest first; the underactuation task sits above all of it, added by
`KinematicControl`; the final damping level (I, I, 0) below):

 1. joint_limits (7)           5. altitude (1)               9. vehicle_position (3) +
 2. horizontal_attitude (1)    6. camera_centering (2)          vehicle_heading (1)
 3. manipulability (1)         7. ee_position (3)           10. arm_shape | arm_stow |
 4. occlusion (1)              8. ee_orientation (3)            arm_transport (7 each)
                                                            11. vehicle_motion (6)

grasp is paper III-B7's list in its order (joint limits, manipulability, occlusion, camera
centering, end-effector position, end-effector orientation, arm preferred shape).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipevision.control.action import Action, ActionManager
from pipevision.control.tasks import Task
from pipevision.control.tasks_arm import (
    ArmShapeTask,
    EndEffectorOrientationTask,
    EndEffectorPositionTask,
    JointLimitsTask,
    ManipulabilityTask,
)
from pipevision.control.tasks_camera import CameraCenteringTask, ElbowOcclusionTask
from pipevision.control.tasks_vehicle import (
    AltitudeTask,
    HorizontalAttitudeTask,
    VehicleHeadingTask,
    VehicleMotionTask,
    VehiclePositionTask,
)
from pipevision.control.uvms import UvmsModel
from pipevision.robot import Q_ARM_GRASP

#: Arm folded back under the sled, out of the cameras' view, for the survey [rad].
Q_ARM_STOW = np.array([0.0, 1.1, -2.1, 0.0, 1.0, 0.0, 0.0])
#: Arm holding the pipe close under the vehicle, for the transport [rad].
Q_ARM_TRANSPORT = np.array([0.0, 0.6, -1.6, 0.0, 1.0, 0.0, 0.0])
for _q in (Q_ARM_STOW, Q_ARM_TRANSPORT):
    _q.setflags(write=False)

SURVEY = Action.of(
    "survey",
    "joint_limits",
    "horizontal_attitude",
    "altitude",
    "vehicle_position",
    "vehicle_heading",
    "arm_stow",
)
GRASP = Action.of(
    "grasp",
    "joint_limits",
    "manipulability",
    "occlusion",
    "camera_centering",
    "ee_position",
    "ee_orientation",
    "arm_shape",
)
TRANSPORT = Action.of(
    "transport",
    "joint_limits",
    "horizontal_attitude",
    "altitude",
    "arm_transport",
    "vehicle_motion",
)


@dataclass(frozen=True)
class MarisTaskGains:
    """Gains [1/s] of the MARIS tasks (the thresholds stay at each task's defaults)."""

    joint_limits: float = 1.0
    manipulability: float = 1.0
    occlusion: float = 0.5
    camera_centering: float = 0.5
    ee_position: float = 0.5
    ee_orientation: float = 0.5
    arm_shape: float = 0.3
    vehicle: float = 0.3


def maris_actions(
    model: UvmsModel,
    gains: MarisTaskGains | None = None,
    transition_time: float = 2.0,
    q_arm_grasp_shape: np.ndarray | None = None,
) -> ActionManager:
    """The MARIS hierarchy (module docstring) with survey, grasp and transport actions.

    Args:
        model: supplies the joint limits.
        gains: task gains; defaults in `MarisTaskGains`.
        transition_time: duration of an action change's activation ramp [s].
        q_arm_grasp_shape: preferred arm shape during the grasp (default `Q_ARM_GRASP`).
    """
    g = gains if gains is not None else MarisTaskGains()
    shape = Q_ARM_GRASP if q_arm_grasp_shape is None else np.asarray(q_arm_grasp_shape, float)
    levels: list[list[Task]] = [
        [JointLimitsTask(model.q_min, model.q_max, gain=g.joint_limits)],
        [HorizontalAttitudeTask(gain=g.vehicle)],
        [ManipulabilityTask(gain=g.manipulability)],
        [ElbowOcclusionTask(gain=g.occlusion)],
        [AltitudeTask(gain=g.vehicle)],
        [CameraCenteringTask(gain=g.camera_centering)],
        [EndEffectorPositionTask(gain=g.ee_position)],
        [EndEffectorOrientationTask(gain=g.ee_orientation)],
        [VehiclePositionTask(gain=g.vehicle), VehicleHeadingTask(gain=g.vehicle)],
        [
            ArmShapeTask(shape, gain=g.arm_shape, name="arm_shape"),
            ArmShapeTask(Q_ARM_STOW, gain=g.arm_shape, name="arm_stow"),
            ArmShapeTask(Q_ARM_TRANSPORT, gain=g.arm_shape, name="arm_transport"),
        ],
        [VehicleMotionTask()],
    ]
    return ActionManager(levels, (SURVEY, GRASP, TRANSPORT), transition_time)
