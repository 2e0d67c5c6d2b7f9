"""pipevision: stereo vision and task-priority control for underwater pipe grasping.

The public API is named in `__all__` and listed, one example each, in docs/api.md. Names are
loaded on first use (module `__getattr__`), so `import pipevision` stays cheap: it imports
neither OpenCV nor open3d, numba, Pinocchio or rerun until a name that needs them is used.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from pipevision.errors import (
    ArgumentError,
    BagFormatError,
    CalibrationError,
    ConfigError,
    DegenerateGeometry,
    ImageError,
    ImplausibleCalibration,
    ModelError,
    OutputError,
    PipevisionError,
    ProvenanceError,
    TransformError,
    UsageError,
)

if TYPE_CHECKING:
    from pipevision.calib_files import load_stereo, save_stereo
    from pipevision.calibration.corners import Board
    from pipevision.calibration.workflow import ArmInput, run_stereo, run_system
    from pipevision.camera import CameraModel
    from pipevision.io.bags.source import BagSource
    from pipevision.io.stream.poses import PosePublisher, PoseSubscriber
    from pipevision.mission.loop import closed_loop
    from pipevision.mission.trial import TrialConfig, TrialResult
    from pipevision.package_data import SIM_CALIB
    from pipevision.pipe_spec import PIPE_LENGTH_M, PIPE_RADIUS_M
    from pipevision.robot import RobotModel
    from pipevision.robot_protocol import RobotLike
    from pipevision.runs.campaign import run_campaign
    from pipevision.sim.render.render_source import RenderSource, make_sample_bag
    from pipevision.sim.render.renderer import Renderer
    from pipevision.sim.render.scenario import ScenarioConfig, random_scene
    from pipevision.stereo import StereoRig
    from pipevision.vision.config_file import dump_pipeline_config, load_pipeline_config
    from pipevision.vision.detection import Detection
    from pipevision.vision.frame import StereoFrame
    from pipevision.vision.frame_source import FrameSource
    from pipevision.vision.pipeline import Pipeline
    from pipevision.vision.pipeline_config import PipelineConfig
    from pipevision.vision.processor import Processor

# public name -> the module that defines it (imported on first use)
_LAZY: dict[str, str] = {
    # vision
    "Pipeline": "pipevision.vision.pipeline",
    "PipelineConfig": "pipevision.vision.pipeline_config",
    "Detection": "pipevision.vision.detection",
    "StereoFrame": "pipevision.vision.frame",
    "FrameSource": "pipevision.vision.frame_source",
    "Processor": "pipevision.vision.processor",
    "load_pipeline_config": "pipevision.vision.config_file",
    "dump_pipeline_config": "pipevision.vision.config_file",
    "PIPE_RADIUS_M": "pipevision.pipe_spec",
    "PIPE_LENGTH_M": "pipevision.pipe_spec",
    "SIM_CALIB": "pipevision.package_data",
    # cameras and calibration files
    "CameraModel": "pipevision.camera",
    "StereoRig": "pipevision.stereo",
    "load_stereo": "pipevision.calib_files",
    "save_stereo": "pipevision.calib_files",
    # calibration runs
    "Board": "pipevision.calibration.corners",
    "ArmInput": "pipevision.calibration.workflow",
    "run_stereo": "pipevision.calibration.workflow",
    "run_system": "pipevision.calibration.workflow",
    # robot model
    "RobotModel": "pipevision.robot",
    "RobotLike": "pipevision.robot_protocol",
    # inputs and outputs
    "BagSource": "pipevision.io.bags.source",
    "RenderSource": "pipevision.sim.render.render_source",
    "make_sample_bag": "pipevision.sim.render.render_source",
    "PosePublisher": "pipevision.io.stream.poses",
    "PoseSubscriber": "pipevision.io.stream.poses",
    # simulation and the closed-loop mission
    "Renderer": "pipevision.sim.render.renderer",
    "ScenarioConfig": "pipevision.sim.render.scenario",
    "random_scene": "pipevision.sim.render.scenario",
    "TrialConfig": "pipevision.mission.trial",
    "TrialResult": "pipevision.mission.trial",
    "closed_loop": "pipevision.mission.loop",
    "run_campaign": "pipevision.runs.campaign",
}

__all__ = [
    # errors (eager: pipevision.errors imports nothing)
    "ArgumentError",
    "BagFormatError",
    "CalibrationError",
    "ConfigError",
    "DegenerateGeometry",
    "ImageError",
    "ImplausibleCalibration",
    "ModelError",
    "OutputError",
    "PipevisionError",
    "ProvenanceError",
    "TransformError",
    "UsageError",
    # the lazy names of _LAZY, in its order
    "Pipeline",
    "PipelineConfig",
    "Detection",
    "StereoFrame",
    "FrameSource",
    "Processor",
    "load_pipeline_config",
    "dump_pipeline_config",
    "PIPE_RADIUS_M",
    "PIPE_LENGTH_M",
    "SIM_CALIB",
    "CameraModel",
    "StereoRig",
    "load_stereo",
    "save_stereo",
    "Board",
    "ArmInput",
    "run_stereo",
    "run_system",
    "RobotModel",
    "RobotLike",
    "BagSource",
    "RenderSource",
    "make_sample_bag",
    "PosePublisher",
    "PoseSubscriber",
    "Renderer",
    "ScenarioConfig",
    "random_scene",
    "TrialConfig",
    "TrialResult",
    "closed_loop",
    "run_campaign",
]


def __getattr__(name: str) -> Any:
    """Import a public name's module on first use and cache the name here."""
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'pipevision' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
