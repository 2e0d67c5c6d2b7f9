"""The closed-loop grasp mission (docs/mission.md): supervisor, perception, loop, the processes.

Campaigns of trials are an application: `pipevision.runs.campaign`.
"""

from pipevision.mission.capture import Capture, CaptureConfig, GripperGeometry
from pipevision.mission.conditions import (
    DEFAULT_CONDITION,
    MISSION_CONDITIONS,
    MissionCondition,
    mission_condition,
)
from pipevision.mission.loop import Trial, closed_loop, grasp_error
from pipevision.mission.perception import (
    Perception,
    PipelinePerception,
    PipeMeasurement,
    TruthPerception,
    TruthPerceptionConfig,
)
from pipevision.mission.supervisor import LIFT, MissionSupervisor, Observation, mission_actions
from pipevision.mission.target import GraspGoal, GraspTarget, grasp_pose
from pipevision.mission.trial import ScenarioRanges, TrialConfig, TrialResult

__all__ = [
    "MISSION_CONDITIONS",
    "DEFAULT_CONDITION",
    "LIFT",
    "Capture",
    "CaptureConfig",
    "GraspGoal",
    "GraspTarget",
    "GripperGeometry",
    "MissionCondition",
    "MissionSupervisor",
    "Observation",
    "Perception",
    "PipeMeasurement",
    "PipelinePerception",
    "ScenarioRanges",
    "Trial",
    "TrialConfig",
    "TrialResult",
    "TruthPerception",
    "TruthPerceptionConfig",
    "closed_loop",
    "mission_condition",
    "grasp_error",
    "grasp_pose",
    "mission_actions",
]
