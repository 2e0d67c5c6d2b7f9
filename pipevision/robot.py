"""The MARIS-like UVMS robot model: URDF, forward kinematics, Jacobians, collision shapes.

The vehicle is the fixed base (`vehicle`, SNAME body frame: x forward, y starboard, z down);
the 7-DOF arm hangs below it from `arm_base`, the gripper has three fingers that are not
arm joints. Frames and numbers are documented in docs/robot.md. A `RobotModel` is not
thread-safe (it reuses one Pinocchio data buffer); build one per thread.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from pipevision.errors import ModelError
from pipevision.package_data import UVMS_URDF
from pipevision.transforms import invert_T, make_T

ARM_JOINT_NAMES = tuple(f"arm_joint_{i}" for i in range(1, 8))
FINGER_JOINT_NAMES = ("finger_1", "finger_2", "finger_3")
REQUIRED_LINKS = ("vehicle", "arm_base", "cam", "palm", "ee")
#: A typical grasp configuration [rad]: the grasp centre 1.50 m forward of and 1.30 m below
#: the vehicle centre, approach axis tilted 15 deg forward of straight down, the thumb forward,
#: the elbow out of the camera's view.
Q_ARM_GRASP = np.array([0.0, -0.27, -0.75, 0.0, 0.76, 0.0, 0.0])
Q_ARM_GRASP.setflags(write=False)
#: Finger angle of a closed (empty) gripper [rad]; 0 is open.
Q_FINGERS_CLOSED = 1.2
#: Nominal stereo baseline along `cam` x [m]; the exact pose comes from the calibration.
STEREO_BASELINE_NOMINAL = 0.28
_SHAPE_KINDS = ("box", "cylinder", "sphere")


@dataclass(frozen=True)
class CollisionShape:
    """One primitive solid of a link (from a URDF <collision> or <visual> element).

    `size` is (x, y, z) full extents [m] for a box, (radius, length) [m] for a cylinder
    along its local z, (radius,) [m] for a sphere. `T_link_shape` (4, 4) places the
    shape's centre and axes in the link frame. `rgba` is the material colour of a visual
    shape, None for collision shapes.
    """

    link: str
    kind: str
    size: tuple[float, ...]
    T_link_shape: np.ndarray
    rgba: tuple[float, float, float, float] | None = None


def _floats(text: str | None, n: int, what: str, default: str | None = None) -> np.ndarray:
    text = default if text is None else text
    try:
        v = np.array([float(x) for x in (text or "").split()])
    except ValueError as err:
        raise ModelError(f"{what}: expected {n} numbers, got {text!r}") from err
    if v.shape != (n,):
        raise ModelError(f"{what}: expected {n} numbers, got {text!r}")
    return v


def _rpy_matrix(rpy: np.ndarray) -> np.ndarray:
    """URDF fixed-axis roll-pitch-yaw: R = Rz(yaw) @ Ry(pitch) @ Rx(roll)."""
    return np.asarray(pin.rpy.rpyToMatrix(*rpy))


def _origin_T(elem: ET.Element, what: str) -> np.ndarray:
    origin = elem.find("origin")
    if origin is None:
        return np.eye(4)
    xyz = _floats(origin.get("xyz"), 3, f"{what} origin xyz", "0 0 0")
    rpy = _floats(origin.get("rpy"), 3, f"{what} origin rpy", "0 0 0")
    return make_T(_rpy_matrix(rpy), xyz)


_Rgba = tuple[float, float, float, float]


def _rgba(elem: ET.Element | None, what: str) -> _Rgba | None:
    """The colour of a <material> element's inline <color>, or None."""
    c = None if elem is None else elem.find("color")
    if c is None:
        return None
    r, g, b, a = (float(x) for x in _floats(c.get("rgba"), 4, f"{what} rgba"))
    return (r, g, b, a)


def _parse_geometry(geom: ET.Element | None, what: str) -> tuple[str, tuple[float, ...]]:
    """Kind and size of the one primitive inside a <geometry> element."""
    solid = list(geom) if geom is not None else []
    if len(solid) != 1 or solid[0].tag not in _SHAPE_KINDS:
        raise ModelError(
            f"{what}: expected one of {_SHAPE_KINDS} in <geometry>, got {[g.tag for g in solid]}; "
            "approximate meshes and capsules with boxes, cylinders and spheres"
        )
    g = solid[0]
    if g.tag == "box":
        size = _floats(g.get("size"), 3, f"{what} box size")
    elif g.tag == "cylinder":
        r = _floats(g.get("radius"), 1, f"{what} cylinder radius")
        size = np.concatenate([r, _floats(g.get("length"), 1, f"{what} cylinder length")])
    else:
        size = _floats(g.get("radius"), 1, f"{what} sphere radius")
    if np.any(size <= 0):
        raise ModelError(f"{what}: {g.tag} sizes must be positive [m], got {size.tolist()}")
    return g.tag, tuple(float(x) for x in size)


def _parse_shapes(root: ET.Element, tag: str, src: str) -> list[CollisionShape]:
    """Every <collision> (or <visual>) primitive of the URDF, in document order."""
    named = {m.get("name", ""): _rgba(m, f"{src}: material") for m in root.findall("material")}
    shapes = []
    for link in root.findall("link"):
        name = link.get("name", "")
        for elem in link.findall(tag):
            what = f"{src}: link {name!r} <{tag}>"
            kind, size = _parse_geometry(elem.find("geometry"), what)
            rgba = None
            mat = elem.find("material")
            if tag == "visual" and mat is not None:
                rgba = _rgba(mat, what) or named.get(mat.get("name", ""))
            T = _origin_T(elem, what)
            T.setflags(write=False)
            shapes.append(CollisionShape(name, kind, size, T, rgba))
    return shapes


def _child(joint: ET.Element) -> str | None:
    child = joint.find("child")
    return None if child is None else child.get("link")


def default_urdf_path() -> Path:
    """Path of the packaged MARIS-like UVMS URDF (`pipevision/data/maris_uvms.urdf`)."""
    return UVMS_URDF


class RobotModel:
    """Fixed-base (vehicle) kinematic model of the UVMS built with Pinocchio from a URDF."""

    def __init__(self, model: pin.Model, urdf_path: Path, root: ET.Element) -> None:
        self._model = model
        self._data = model.createData()
        self.urdf_path = urdf_path
        src = str(urdf_path)
        self._collision = _parse_shapes(root, "collision", src)
        self._visual = _parse_shapes(root, "visual", src)
        self.link_names: tuple[str, ...] = tuple(lk.get("name", "") for lk in root.findall("link"))
        self._frame_ids = {n: model.getFrameId(n, pin.FrameType.BODY) for n in self.link_names}
        joints = {model.names[i]: i for i in range(1, model.njoints)}
        missing = [n for n in ARM_JOINT_NAMES + FINGER_JOINT_NAMES if n not in joints]
        missing += [n for n in REQUIRED_LINKS if n not in self.link_names]
        if missing:
            raise ModelError(
                f"{src}: missing joints/links {missing}; a UVMS URDF needs revolute joints "
                f"{ARM_JOINT_NAMES + FINGER_JOINT_NAMES} and links {REQUIRED_LINKS}"
            )
        if model.nq != model.nv:
            raise ModelError(f"{src}: only revolute/prismatic joints are supported (nq != nv)")
        self._iq_arm = np.array([model.joints[joints[n]].idx_q for n in ARM_JOINT_NAMES])
        self._iq_fingers = np.array([model.joints[joints[n]].idx_q for n in FINGER_JOINT_NAMES])
        self._iv_arm = np.array([model.joints[joints[n]].idx_v for n in ARM_JOINT_NAMES])
        self.arm_joint_names = ARM_JOINT_NAMES
        self.finger_joint_names = FINGER_JOINT_NAMES
        q0 = np.zeros(model.nq)
        poses = self._poses(q0)
        self.T_vehicle_base = poses["arm_base"]
        self.T_vehicle_cam = poses["cam"]
        self.T_base_cam = invert_T(self.T_vehicle_base) @ self.T_vehicle_cam
        for T in (self.T_vehicle_base, self.T_vehicle_cam, self.T_base_cam):
            T.setflags(write=False)  # fixed mounts: shared, read-only (4, 4)

    @classmethod
    def load(cls, path: str | Path | None = None) -> RobotModel:
        """Load a UVMS URDF (default: the packaged data/maris_uvms.urdf).

        Raises:
            ModelError: the file is missing or malformed, or lacks a needed joint or link.
        """
        p = Path(path) if path is not None else default_urdf_path()
        try:
            text = p.read_text()
        except OSError as err:
            raise ModelError(f"cannot read URDF {p}: {err}; pass an existing .urdf file") from err
        try:
            root = ET.fromstring(text)
        except ET.ParseError as err:
            raise ModelError(f"URDF {p} is not well-formed XML: {err}") from err
        if root.tag != "robot":
            raise ModelError(f"URDF {p}: expected a <robot> root element, got <{root.tag}>")
        if root.find("link[@name='vehicle']") is None:
            raise ModelError(f"URDF {p}: no link named 'vehicle' (the fixed root)")
        try:
            model = pin.buildModelFromXML(text)
        except (RuntimeError, ValueError) as err:
            raise ModelError(f"Pinocchio cannot build a model from URDF {p}: {err}") from err
        parents = [j.get("name") for j in root.iter("joint") if _child(j) == "vehicle"]
        if parents:
            raise ModelError(
                f"URDF {p}: 'vehicle' must be the root link, joint {parents[0]!r} moves it"
            )
        return cls(model, p, root)

    @property
    def pin_model(self) -> pin.Model:
        """The fixed-base Pinocchio model (arm joints, then fingers, in its own q order)."""
        return self._model

    @property
    def q_min(self) -> np.ndarray:
        """(7,) lower arm joint limits [rad]."""
        return self._model.lowerPositionLimit[self._iq_arm].copy()

    @property
    def q_max(self) -> np.ndarray:
        """(7,) upper arm joint limits [rad]."""
        return self._model.upperPositionLimit[self._iq_arm].copy()

    @property
    def qdot_max(self) -> np.ndarray:
        """(7,) arm joint velocity limits [rad/s]."""
        return self._model.velocityLimit[self._iq_arm].copy()

    @property
    def finger_q_max(self) -> np.ndarray:
        """(3,) upper finger joint limits [rad] (0 is open)."""
        return self._model.upperPositionLimit[self._iq_fingers].copy()

    def configuration(
        self, q_arm: np.ndarray, q_fingers: np.ndarray | float | None = None
    ) -> np.ndarray:
        """Pinocchio configuration (nq,) from arm (7,) and finger (3,) angles [rad]."""
        q_arm = np.asarray(q_arm, dtype=float)
        if q_arm.shape != (7,) or not np.all(np.isfinite(q_arm)):
            raise ModelError(f"q_arm: expected 7 finite joint angles, shape (7,), got {q_arm!r}")
        qf = np.zeros(3) if q_fingers is None else np.asarray(q_fingers, dtype=float)
        if qf.shape == ():
            qf = np.full(3, float(qf))
        if qf.shape != (3,) or not np.all(np.isfinite(qf)):
            raise ModelError(f"q_fingers: expected a float or shape (3,), got {q_fingers!r}")
        q = np.zeros(self._model.nq)
        q[self._iq_arm] = q_arm
        q[self._iq_fingers] = qf
        return q

    def _poses(self, q: np.ndarray) -> dict[str, np.ndarray]:
        pin.framesForwardKinematics(self._model, self._data, q)
        return {n: self._data.oMf[i].homogeneous.copy() for n, i in self._frame_ids.items()}

    def fk(
        self, q_arm: np.ndarray, q_fingers: np.ndarray | float | None = None
    ) -> dict[str, np.ndarray]:
        """Every link's pose T_vehicle_link (4, 4) at arm angles (7,) and finger angles [rad].

        `q_fingers` is (3,), one float for all three, or None (open).
        """
        return self._poses(self.configuration(q_arm, q_fingers))

    def _check_link(self, link: str) -> None:
        if link not in self._frame_ids:
            raise ModelError(f"unknown link {link!r}; known links: {list(self.link_names)}")

    def link_pose(
        self,
        q_arm: np.ndarray,
        link: str,
        frame: str = "vehicle",
        q_fingers: np.ndarray | float | None = None,
    ) -> np.ndarray:
        """Pose (4, 4) of `link` in `frame` ("vehicle": T_vehicle_link, "base": T_base_link)."""
        self._check_link(link)
        if frame not in ("vehicle", "base"):
            raise ModelError(f"frame: expected 'vehicle' or 'base', got {frame!r}")
        T = self.fk(q_arm, q_fingers)[link]
        return T if frame == "vehicle" else invert_T(self.T_vehicle_base) @ T

    def shapes(self) -> list[CollisionShape]:
        """Collision primitives of every link (vehicle included; filter on `shape.link`)."""
        return list(self._collision)

    def visual_shapes(self) -> list[CollisionShape]:
        """Visual primitives of every link, with their colours, for renderers."""
        return list(self._visual)

    def _place(
        self,
        shapes: list[CollisionShape],
        q_arm: np.ndarray,
        q_fingers: np.ndarray | float | None,
    ) -> list[tuple[CollisionShape, np.ndarray]]:
        poses = self.fk(q_arm, q_fingers)
        return [(s, poses[s.link] @ s.T_link_shape) for s in shapes]

    def shape_poses(
        self, q_arm: np.ndarray, q_fingers: np.ndarray | float | None = None
    ) -> list[tuple[CollisionShape, np.ndarray]]:
        """Each collision shape with its pose T_vehicle_shape (4, 4)."""
        return self._place(self._collision, q_arm, q_fingers)

    def visual_poses(
        self, q_arm: np.ndarray, q_fingers: np.ndarray | float | None = None
    ) -> list[tuple[CollisionShape, np.ndarray]]:
        """Each visual shape with its pose T_vehicle_shape (4, 4)."""
        return self._place(self._visual, q_arm, q_fingers)

    def jacobian(
        self, q_arm: np.ndarray, frame: str = "ee", expressed_in: str = "base"
    ) -> np.ndarray:
        """Geometric Jacobian (6, 7) of a link frame w.r.t. the arm joints [m/rad, 1].

        Rows are [v; omega] of the frame origin, in the axes of `expressed_in` ("base", the
        arm base, or "vehicle"): Pinocchio's LOCAL_WORLD_ALIGNED, rotated. The fingers do not
        move any arm link, so they are left open.
        """
        self._check_link(frame)
        if expressed_in not in ("base", "vehicle"):
            raise ModelError(f"expressed_in: expected 'base' or 'vehicle', got {expressed_in!r}")
        q = self.configuration(q_arm)
        pin.computeJointJacobians(self._model, self._data, q)
        pin.updateFramePlacements(self._model, self._data)
        J = pin.getFrameJacobian(
            self._model, self._data, self._frame_ids[frame], pin.LOCAL_WORLD_ALIGNED
        )[:, self._iv_arm]
        if expressed_in == "base":
            R = self.T_vehicle_base[:3, :3].T
            J = np.vstack([R @ J[:3], R @ J[3:]])
        return np.asarray(J)
