"""How a bag's IMU and odometry reach its frames: `bag_motion` (gravity axes, the camera's pose).

A bag's IMU measures in its own axes (`imu_frame`: the camera's, the vehicle's FRD or REP 103's
FLU) and its nav_msgs/Odometry poses the vehicle's base_link; both need the camera in the
vehicle (`T_vehicle_cam`: the calibration's system extrinsics, else the robot model's).
process-bag and stream read both the same way.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pipevision.errors import BagFormatError
from pipevision.io.bags.topics import BagTopics
from pipevision.transforms import make_T

# IMU axes -> `cam` for the IMU frames `imu_rotation` knows (vehicle: SNAME x fwd, y stbd, z down;
# vehicle_flu: ROS REP 103 base_link x fwd, y left, z up).
IMU_FRAMES = ("cam", "vehicle", "vehicle_flu")
# between the vehicle frame and REP 103's base_link (y, z flipped): R_vehicle_flu = R_flu_vehicle
_R_VEHICLE_FLU = np.diag([1.0, -1.0, -1.0])


@dataclass(frozen=True)
class BagMotion:
    """What a `BagSource` needs to give its frames gravity and the camera's pose."""

    R_cam_imu: np.ndarray | None  # (3, 3) IMU axes into `cam`; None: no IMU topic
    T_child_cam: np.ndarray | None  # (4, 4) `cam` in the odometry's child frame; None: no odometry


def imu_rotation(imu_frame: str, T_vehicle_cam: np.ndarray | None = None) -> np.ndarray:
    """R_cam_imu (3, 3) for an IMU whose axes are those of `imu_frame` (one of IMU_FRAMES)."""
    if imu_frame == "cam":
        return np.eye(3)
    if imu_frame not in IMU_FRAMES:
        raise BagFormatError(f"imu frame {imu_frame!r}: expected one of {IMU_FRAMES}")
    if T_vehicle_cam is None:
        raise BagFormatError(f"imu frame {imu_frame!r} needs T_vehicle_cam (system extrinsics)")
    R_cam_vehicle = np.asarray(T_vehicle_cam, float)[:3, :3].T
    return R_cam_vehicle @ (_R_VEHICLE_FLU if imu_frame == "vehicle_flu" else np.eye(3))


def odometry_camera(T_vehicle_cam: np.ndarray) -> np.ndarray:
    """(4, 4) the camera in a nav_msgs/Odometry child frame, from `cam` in the vehicle frame.

    The child frame is ROS REP 103's base_link (x forward, y left, z up); the vehicle frame is
    x forward, y starboard, z down (`pipevision.robot`).
    """
    return make_T(_R_VEHICLE_FLU, np.zeros(3)) @ np.asarray(T_vehicle_cam, float)  # T_flu_vehicle


def bag_motion(topics: BagTopics, imu_frame: str, calib: Path) -> BagMotion:
    """The motion settings of a bag with `topics`, its IMU in `imu_frame` axes.

    `R_cam_imu` is None without an IMU topic; `T_child_cam` None without an Odometry topic.
    The camera's motion between frames (`StereoFrame.T_world_cam`) is what the line tracking
    predicts with. The vehicle frames need T_vehicle_cam (`vehicle_camera(calib)`).
    """
    imu, odom = topics.imu is not None, topics.odom is not None
    vehicle = vehicle_camera(calib) if odom or (imu and imu_frame != "cam") else None
    return BagMotion(
        R_cam_imu=imu_rotation(imu_frame, vehicle) if imu else None,
        T_child_cam=odometry_camera(vehicle) if vehicle is not None and odom else None,
    )


def vehicle_camera(calib: Path) -> np.ndarray:
    """T_vehicle_cam (4, 4): `calib/system_extrinsics.yaml` when there, else the robot model's."""
    from pipevision.calib_files import find_system_extrinsics

    system = find_system_extrinsics(calib)
    if system is not None:
        return np.asarray(system.T_vehicle_cam, float)
    from pipevision.robot import RobotModel

    return np.asarray(RobotModel.load().T_vehicle_cam, float)
