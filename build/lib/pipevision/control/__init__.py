"""Control: iCAT task-priority kinematic control, dynamic control layer, thruster allocation."""

# Kinematic control layer (iCAT TPIK, tasks, actions): docs/control.md
from pipevision.control.action import Action, ActionManager, Level
from pipevision.control.icat import (
    decreasing_bell,
    icat_pinv,
    increasing_bell,
    raised_cosine,
    regularized_inverse,
    saturate,
    tpik,
)
from pipevision.control.kcl import KclConfig, KclOutput, KinematicControl
from pipevision.control.maris import (
    GRASP,
    Q_ARM_STOW,
    Q_ARM_TRANSPORT,
    SURVEY,
    TRANSPORT,
    MarisTaskGains,
    maris_actions,
)
from pipevision.control.numdiff import numerical_jacobian
from pipevision.control.tasks import Task, TaskContext, TaskOutput
from pipevision.control.tasks_arm import (
    ArmShapeTask,
    EndEffectorOrientationTask,
    EndEffectorPositionTask,
    JointLimitsTask,
    ManipulabilityTask,
    manipulability,
    manipulability_gradient,
)
from pipevision.control.tasks_camera import CameraCenteringTask, ElbowOcclusionTask
from pipevision.control.tasks_vehicle import (
    AltitudeTask,
    HorizontalAttitudeTask,
    UnderactuationTask,
    VehicleHeadingTask,
    VehicleMotionTask,
    VehiclePositionTask,
)
from pipevision.control.uvms import N_ARM, N_DOF, N_VEHICLE, UvmsKinematics, UvmsModel

__all__ = [
    # kinematic control layer
    "GRASP",
    "N_ARM",
    "N_DOF",
    "N_VEHICLE",
    "Q_ARM_STOW",
    "Q_ARM_TRANSPORT",
    "SURVEY",
    "TRANSPORT",
    "Action",
    "ActionManager",
    "AltitudeTask",
    "ArmShapeTask",
    "CameraCenteringTask",
    "ElbowOcclusionTask",
    "EndEffectorOrientationTask",
    "EndEffectorPositionTask",
    "HorizontalAttitudeTask",
    "JointLimitsTask",
    "KclConfig",
    "KclOutput",
    "KinematicControl",
    "Level",
    "ManipulabilityTask",
    "MarisTaskGains",
    "Task",
    "TaskContext",
    "TaskOutput",
    "UnderactuationTask",
    "UvmsKinematics",
    "UvmsModel",
    "VehicleHeadingTask",
    "VehicleMotionTask",
    "VehiclePositionTask",
    "decreasing_bell",
    "icat_pinv",
    "increasing_bell",
    "manipulability",
    "manipulability_gradient",
    "maris_actions",
    "numerical_jacobian",
    "raised_cosine",
    "regularized_inverse",
    "saturate",
    "tpik",
]
