"""Whether the closing gripper catches the pipe, and at which finger angle: from geometry.

The simulated gripper (`pipevision.sim.plant.arm_plant.Gripper`) needs the finger angle at which the
fingers meet the pipe (`contact_angle_rad`); None lets them close on nothing. This module
computes it from the TRUE pipe pose relative to the TRUE end-effector frame `ee` (z = approach,
the fingers close across x, the pipe should lie along y):

- the pipe is caught when its axis passes near the grasp centre (|x| small, z between the palm
  and the finger tips), roughly along y, and the gripper is not off the pipe's ends;
- the closing fingers centre a caught pipe across x, so the contact angle is the first finger
  angle at which a finger (the robot model's finger boxes, as segments of half their thickness)
  touches the centred cylinder.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipevision.robot import Q_ARM_GRASP, RobotModel
from pipevision.transforms import invert_T


@dataclass(frozen=True)
class CaptureConfig:
    """The region of pipe poses in `ee` that the closing fingers catch."""

    max_offset_m: float = 0.035  # |x| of the axis at the grasp centre (fingers 0.19 m open)
    depth_range_m: tuple[float, float] = (-0.015, 0.045)  # z of the axis: palm .. under tips
    max_axis_angle_rad: float = 0.5  # angle between the pipe axis and ee y (about 30 deg)
    end_margin_m: float = 0.09  # the palm (r 0.085 m) must sit inside the pipe's ends
    finger_half_thickness_m: float = 0.01  # finger boxes are 0.02 m thick


@dataclass(frozen=True)
class Capture:
    """The pipe seen from the gripper."""

    caught: bool  # inside the capture region
    contact_angle_rad: float | None  # finger angle of first contact, None: no contact
    offset_m: float  # distance of the axis from the grasp centre [m]
    axis_angle_rad: float  # angle between the pipe axis and ee y [rad]
    reason: str  # "" or which bound failed


class GripperGeometry:
    """Finger segments in `ee` over a grid of finger angles, from the robot model."""

    def __init__(self, robot: RobotModel | None = None, n_angles: int = 126) -> None:
        robot = robot if robot is not None else RobotModel.load()
        q_max = float(np.max(robot.finger_q_max))
        self.angles = np.linspace(0.0, q_max, n_angles)
        T_ee_vehicle = invert_T(robot.link_pose(Q_ARM_GRASP, "ee", "vehicle"))
        s = np.linspace(-0.5, 0.5, 6)
        pts = []
        for a in self.angles:
            P = []
            for shape, T_vehicle_shape in robot.visual_poses(Q_ARM_GRASP, float(a)):
                if not shape.link.startswith("finger"):
                    continue
                T = T_ee_vehicle @ T_vehicle_shape
                P.append(T[:3, 3] + np.outer(s * shape.size[2], T[:3, 2]))
            pts.append(np.concatenate(P))
        self.points_ee = np.asarray(pts)  # (n_angles, M, 3) finger points in `ee` [m]

    def finger_points(self, angle_rad: float) -> np.ndarray:
        """(M, 3) finger points in `ee` at the grid angle nearest `angle_rad`."""
        i = int(np.argmin(np.abs(self.angles - angle_rad)))
        return self.points_ee[i]

    def capture(
        self,
        T_ee_pipe: np.ndarray,
        radius_m: float,
        length_m: float,
        cfg: CaptureConfig | None = None,
    ) -> Capture:
        """Capture state of a pipe at T_ee_pipe (4, 4; x = axis, origin mid-pipe) in `ee`."""
        cfg = cfg if cfg is not None else CaptureConfig()
        c, d = T_ee_pipe[:3, 3], T_ee_pipe[:3, 0]
        s = -float(c @ d)
        p0 = c + s * d  # axis point nearest the grasp centre
        angle = float(np.arccos(min(1.0, abs(float(d[1])))))
        offset = float(np.linalg.norm(p0))
        reason = ""
        if abs(s) > length_m / 2 - cfg.end_margin_m:
            reason = f"gripper {abs(s):.2f} m from mid-pipe: off the pipe's end"
        elif angle > cfg.max_axis_angle_rad:
            reason = f"axis {np.degrees(angle):.0f} deg from the fingers' closing plane normal"
        elif abs(p0[0]) > cfg.max_offset_m:
            reason = f"axis {p0[0] * 100:+.1f} cm across the fingers"
        elif not cfg.depth_range_m[0] <= p0[2] <= cfg.depth_range_m[1]:
            reason = f"axis {p0[2] * 100:+.1f} cm along the approach"
        if reason:
            return Capture(False, None, offset, angle, reason)
        # centred across x by the closing fingers: distance of finger points to the line
        # {x = 0, z = p0_z} along y
        P = self.points_ee
        dist = np.hypot(P[..., 0], P[..., 2] - p0[2])
        touch = np.any(dist <= radius_m + cfg.finger_half_thickness_m, axis=1)
        if not touch.any():
            return Capture(True, None, offset, angle, "no finger reaches the pipe")
        return Capture(True, float(self.angles[int(np.argmax(touch))]), offset, angle, "")
