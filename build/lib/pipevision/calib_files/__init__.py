"""Calibration files: ROS camera_calibration pairs, Kalibr camchain.yaml, system extrinsics.

- `ros`: one camera per ROS YAML file; a folder's `left.yaml` + `right.yaml` as a StereoRig
  (`load_stereo`, which falls back to a folder's `camchain.yaml`), and its rectification.
- `kalibr`: a Kalibr `camchain.yaml` (cam0 = left, cam1 = right).
- `system`: the camera's pose on the vehicle and relative to the arm base.

Every reader raises CalibrationError naming the file, the field and what was expected, for
any content of the file (tests/test_calib_files_fuzz.py).
"""

from pipevision.calib_files.kalibr import kalibr_cannot_hold, load_kalibr, save_kalibr
from pipevision.calib_files.ros import (
    load_ros_camera,
    load_stereo,
    load_stereo_rectification,
    save_ros_camera,
    save_stereo,
)
from pipevision.calib_files.system import (
    SYSTEM_EXTRINSICS_FILE,
    SystemExtrinsics,
    find_system_extrinsics,
    load_system_extrinsics,
    save_system_extrinsics,
)

__all__ = [
    "SYSTEM_EXTRINSICS_FILE",
    "SystemExtrinsics",
    "find_system_extrinsics",
    "kalibr_cannot_hold",
    "load_kalibr",
    "load_ros_camera",
    "load_stereo",
    "load_stereo_rectification",
    "load_system_extrinsics",
    "save_kalibr",
    "save_ros_camera",
    "save_stereo",
    "save_system_extrinsics",
]
