"""Checkerboard calibration: stereo intrinsics and extrinsics, and the camera-to-arm extrinsics.

- corners: board geometry, corner detection with sub-pixel refinement and a grid check.
- intrinsics / stereo_calib: per-camera, then stereo calibration, with outlier views.
- handeye / system_calib: the camera in the arm base from a board on the wrist (or eye-in-hand).
- arm_poses: joint-state and 4x4 pose files; workflow: file-level runs behind the CLI;
  report: JSON, plots and summaries; board_images: simple synthetic board views (the sets
  rendered in water with the arm are the simulator's: `pipevision.sim.render.calibration_set`).

The file-level entry points (run_stereo, run_system, ArmInput) load matplotlib, so they are
imported on first use.
"""

from __future__ import annotations

import importlib
from typing import Any

from pipevision.calibration.arm_poses import load_joint_states, load_pose_file
from pipevision.calibration.corners import Board, Detection, detect_files, find_corners
from pipevision.calibration.handeye import (
    HandEyeResult,
    average_poses,
    calibrate_hand_eye,
    consistent_labels,
)
from pipevision.calibration.intrinsics import CalibConfig, MonoCalibration, calibrate_camera
from pipevision.calibration.stereo_calib import StereoCalibration, calibrate_stereo_files
from pipevision.calibration.system_calib import (
    SystemCalibration,
    SystemConfig,
    calibrate_system_files,
)

_LAZY = {
    "ArmInput": "pipevision.calibration.workflow",
    "run_stereo": "pipevision.calibration.workflow",
    "run_system": "pipevision.calibration.workflow",
    "SyntheticSetConfig": "pipevision.calibration.board_images",
    "BoardImager": "pipevision.calibration.board_images",
}

__all__ = [
    "Board",
    "CalibConfig",
    "Detection",
    "HandEyeResult",
    "MonoCalibration",
    "StereoCalibration",
    "SystemCalibration",
    "SystemConfig",
    "average_poses",
    "calibrate_camera",
    "calibrate_hand_eye",
    "calibrate_stereo_files",
    "calibrate_system_files",
    "consistent_labels",
    "detect_files",
    "find_corners",
    "load_joint_states",
    "load_pose_file",
    *_LAZY,
]


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'pipevision.calibration' has no attribute {name!r}")
