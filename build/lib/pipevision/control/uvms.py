"""The UVMS free-floating kinematic model: the vehicle's 6 DOF plus the 7 arm joints.

The system velocity is the paper's y_dot = [q_dot (7); v (6)] (eq. 2): arm joint rates [rad/s],
then the vehicle's linear [m/s] and angular [rad/s] velocity in the `vehicle` frame (SNAME body
axes: x forward, y starboard, z down). Pinocchio's free-flyer velocity is also in the local
(vehicle) frame but comes first: `UvmsModel` permutes the columns. A configuration `c` is
Pinocchio's q (14,): vehicle position [m] in `world` (NED: z down), vehicle orientation as a
quaternion `quat_xyzw`, then the 7 arm angles [rad]; so c has 14 entries, y_dot 13. Jacobians
have rows [v; omega]: the velocity of the frame's origin and the frame's angular velocity, both
in `world` axes (Pinocchio's LOCAL_WORLD_ALIGNED).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from pipevision.errors import ModelError
from pipevision.robot import RobotModel
from pipevision.transforms import skew

N_ARM = 7  # arm joints, first in y_dot
N_VEHICLE = 6  # vehicle DOF, last in y_dot: [linear; angular] in the vehicle frame
N_DOF = N_ARM + N_VEHICLE
#: Frames the control tasks need: `arm_link_3` is the elbow (the T-shaped link).
DEFAULT_FRAMES = ("vehicle", "arm_base", "cam", "arm_link_3", "ee")


@dataclass(frozen=True)
class UvmsKinematics:
    """Poses and Jacobians of the UVMS at one configuration (computed once, read by the tasks)."""

    q_arm: np.ndarray  # (7,) arm joint angles [rad]
    poses: dict[str, np.ndarray]  # frame -> T_world_frame (4, 4)
    jacobians: dict[str, np.ndarray]  # frame -> (6, 13) [v; omega] in world axes, y_dot order

    def T(self, frame: str) -> np.ndarray:
        """Pose T_world_frame (4, 4) of a frame."""
        return self.poses[frame]

    def J(self, frame: str) -> np.ndarray:
        """(6, 13) Jacobian of a frame: rows [v; omega] of its origin in world axes."""
        return self.jacobians[frame]

    @property
    def T_world_vehicle(self) -> np.ndarray:
        """(4, 4) vehicle pose in world."""
        return self.poses["vehicle"]

    def point_jacobian(self, frame: str, p_frame: np.ndarray) -> np.ndarray:
        """(3, 13) Jacobian of the world velocity of a point fixed in `frame` (p_frame (3,) [m])."""
        T = self.poses[frame]
        J = self.jacobians[frame]
        return J[:3] - skew(T[:3, :3] @ p_frame) @ J[3:]

    def point(self, frame: str, p_frame: np.ndarray) -> np.ndarray:
        """(3,) world position [m] of a point fixed in `frame`."""
        T = self.poses[frame]
        return T[:3, :3] @ p_frame + T[:3, 3]


class UvmsModel:
    """Free-floating Pinocchio model of the UVMS (fingers locked open), y_dot = [q_dot; v]."""

    def __init__(self, robot: RobotModel, frames: tuple[str, ...] = DEFAULT_FRAMES) -> None:
        full = pin.buildModelFromUrdf(str(robot.urdf_path), pin.JointModelFreeFlyer())
        keep = set(robot.arm_joint_names)
        lock = [i for i in range(2, full.njoints) if full.names[i] not in keep]
        self.robot = robot
        self.model = pin.buildReducedModel(full, lock, pin.neutral(full)) if lock else full
        self._data = self.model.createData()
        names = list(self.model.names)
        missing = [f for f in frames if not self.model.existFrame(f)]
        if missing or any(j not in names for j in robot.arm_joint_names):
            raise ModelError(
                f"{robot.urdf_path}: frames {missing} or arm joints missing from the model; "
                f"the UVMS control needs frames {frames} and joints {robot.arm_joint_names}"
            )
        self.frames = frames
        self._fid = {f: self.model.getFrameId(f) for f in frames}
        iv_arm = [self.model.joints[names.index(j)].idx_v for j in robot.arm_joint_names]
        iq_arm = [self.model.joints[names.index(j)].idx_q for j in robot.arm_joint_names]
        self._iq_arm = np.array(iq_arm)
        # y_dot[i] = v_pin[perm[i]]: arm joints first, then the free flyer's [v; omega]
        self._perm = np.array(iv_arm + list(range(6)))
        if self.model.nv != N_DOF or sorted(self._perm) != list(range(N_DOF)):
            raise ModelError(
                f"{robot.urdf_path}: expected {N_ARM} arm joints on a free-floating vehicle "
                f"(nv = {N_DOF}), got nv = {self.model.nv}"
            )
        self.q_min = robot.q_min  # (7,) [rad]
        self.q_max = robot.q_max  # (7,) [rad]
        self.qdot_max = robot.qdot_max  # (7,) [rad/s]

    @classmethod
    def load(cls, path: str | Path | None = None) -> UvmsModel:
        """Build the model from a UVMS URDF (default: the packaged data/maris_uvms.urdf)."""
        return cls(RobotModel.load(path))

    @property
    def nq(self) -> int:
        """Size of a configuration c (14: position, quat_xyzw, 7 angles)."""
        return int(self.model.nq)

    def configuration(self, q_arm: np.ndarray, T_world_vehicle: np.ndarray) -> np.ndarray:
        """Configuration c (14,) from arm angles (7,) [rad] and the vehicle pose (4, 4)."""
        q_arm = np.asarray(q_arm, dtype=float)
        if q_arm.shape != (N_ARM,):
            raise ModelError(f"q_arm: expected shape ({N_ARM},), got {q_arm.shape}")
        c = np.zeros(self.model.nq)
        c[:7] = pin.SE3ToXYZQUAT(pin.SE3(np.asarray(T_world_vehicle, dtype=float)))
        c[self._iq_arm] = q_arm
        return c

    def split(self, c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(q_arm (7,), T_world_vehicle (4, 4)) of a configuration."""
        c = np.asarray(c, dtype=float)
        return c[self._iq_arm].copy(), pin.XYZQUATToSE3(c[:7]).homogeneous

    def to_pinocchio_velocity(self, ydot: np.ndarray) -> np.ndarray:
        """Pinocchio's v (13,) (free flyer first) from y_dot = [q_dot; v] (13,)."""
        v = np.empty(N_DOF)
        v[self._perm] = ydot
        return v

    def integrate(self, c: np.ndarray, ydot: np.ndarray, dt: float = 1.0) -> np.ndarray:
        """Configuration reached from c moving at the constant velocity y_dot (13,) for dt [s]."""
        ydot = np.asarray(ydot, dtype=float)
        if ydot.shape != (N_DOF,):
            raise ModelError(
                f"y_dot: expected shape ({N_DOF},) = [q_dot (7); v (6)], got {ydot.shape}"
            )
        v = self.to_pinocchio_velocity(ydot) * dt
        return pin.integrate(self.model, np.asarray(c, dtype=float), v)

    def kinematics(self, c: np.ndarray) -> UvmsKinematics:
        """Poses and (6, 13) Jacobians of every control frame at configuration c (14,)."""
        c = np.asarray(c, dtype=float)
        if c.shape != (self.model.nq,):
            raise ModelError(
                f"c: expected a configuration of shape ({self.model.nq},), got {c.shape}; "
                "build one with UvmsModel.configuration(q_arm, T_world_vehicle)"
            )
        model, data = self.model, self._data
        pin.computeJointJacobians(model, data, c)
        pin.updateFramePlacements(model, data)
        poses, jacobians = {}, {}
        for f, i in self._fid.items():
            poses[f] = data.oMf[i].homogeneous.copy()
            J = pin.getFrameJacobian(model, data, i, pin.LOCAL_WORLD_ALIGNED)
            jacobians[f] = J[:, self._perm]
        return UvmsKinematics(c[self._iq_arm].copy(), poses, jacobians)
