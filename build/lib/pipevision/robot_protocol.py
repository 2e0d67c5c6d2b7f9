"""`RobotLike`: what the vision, renderer, calibration and plant need of a robot model.

`pipevision.robot.RobotModel` (Pinocchio, from a URDF) is the implementation; this Protocol
lets modules type their `robot` parameter without importing Pinocchio, and lets tests pass a
small stand-in. Poses are (4, 4) float arrays `T_a_b` (frame names as in docs/frames.md);
angles are [rad].
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Protocol, runtime_checkable

import numpy as np

if TYPE_CHECKING:
    from pipevision.robot import CollisionShape

#: Finger angles: (3,) per finger, one float for all three, or None (open) [rad].
FingerAngles = np.ndarray | float | None


@runtime_checkable
class RobotLike(Protocol):
    """A UVMS model: fixed camera and arm mounts, arm kinematics, link shapes and limits."""

    @property
    def urdf_path(self) -> Path:
        """The URDF the model was built from."""
        ...

    @property
    def arm_joint_names(self) -> tuple[str, ...]:
        """The 7 arm joints, in the order of `q_arm`."""
        ...

    @property
    def T_vehicle_base(self) -> np.ndarray:
        """(4, 4) arm base in `vehicle`."""
        ...

    @property
    def T_vehicle_cam(self) -> np.ndarray:
        """(4, 4) left camera in `vehicle`."""
        ...

    @property
    def T_base_cam(self) -> np.ndarray:
        """(4, 4) left camera in the arm base."""
        ...

    @property
    def q_min(self) -> np.ndarray:
        """(7,) lower arm joint limits [rad]."""
        ...

    @property
    def q_max(self) -> np.ndarray:
        """(7,) upper arm joint limits [rad]."""
        ...

    @property
    def qdot_max(self) -> np.ndarray:
        """(7,) arm joint velocity limits [rad/s]."""
        ...

    @property
    def finger_q_max(self) -> np.ndarray:
        """(3,) upper finger joint limits [rad] (0 is open)."""
        ...

    def fk(self, q_arm: np.ndarray, q_fingers: FingerAngles = None) -> dict[str, np.ndarray]:
        """Every link's pose T_vehicle_link (4, 4) at arm angles (7,) and finger angles."""
        ...

    def link_pose(
        self,
        q_arm: np.ndarray,
        link: str,
        frame: str = "vehicle",
        q_fingers: FingerAngles = None,
    ) -> np.ndarray:
        """Pose (4, 4) of `link` in `frame` ("vehicle" or "base")."""
        ...

    def shapes(self) -> list[CollisionShape]:
        """Collision primitives of every link."""
        ...

    def shape_poses(
        self, q_arm: np.ndarray, q_fingers: FingerAngles = None
    ) -> list[tuple[CollisionShape, np.ndarray]]:
        """Each collision shape with its pose T_vehicle_shape (4, 4)."""
        ...

    def visual_poses(
        self, q_arm: np.ndarray, q_fingers: FingerAngles = None
    ) -> list[tuple[CollisionShape, np.ndarray]]:
        """Each visual shape with its pose T_vehicle_shape (4, 4)."""
        ...
