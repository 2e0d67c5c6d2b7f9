"""Tests of pipevision.robot: the MARIS-like UVMS URDF, FK, Jacobians, shapes, errors."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from pipevision.errors import ModelError
from pipevision.robot import (
    ARM_JOINT_NAMES,
    FINGER_JOINT_NAMES,
    Q_ARM_GRASP,
    Q_FINGERS_CLOSED,
    RobotModel,
    default_urdf_path,
)
from pipevision.transforms import invert_T, make_T, rot_z, transform_points

FX, W, H = 1150.0, 1292, 964
ARM_LINKS = tuple(f"arm_link_{i}" for i in range(1, 8))
GRIPPER_LINKS = ("palm", "finger_link_1", "finger_link_2", "finger_link_3")


@pytest.fixture(scope="module")
def robot() -> RobotModel:
    return RobotModel.load()


def _random_q(robot: RobotModel, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    q_arm = rng.uniform(robot.q_min, robot.q_max)
    q_fingers = rng.uniform(0.0, robot.finger_q_max)
    return q_arm, q_fingers


def _hand_fk(path: Path, q: dict[str, float]) -> dict[str, np.ndarray]:
    """T_vehicle_link by multiplying URDF joint transforms read with xml.etree and scipy."""
    root = ET.parse(path).getroot()
    by_child = {}
    for j in root.iter("joint"):
        o = j.find("origin")
        xyz = [float(v) for v in o.get("xyz", "0 0 0").split()]
        rpy = [float(v) for v in o.get("rpy", "0 0 0").split()]
        T_origin = make_T(Rotation.from_euler("xyz", rpy).as_matrix(), xyz)
        ax = j.find("axis")
        axis = np.array([float(v) for v in ax.get("xyz").split()]) if ax is not None else None
        by_child[j.find("child").get("link")] = (j.find("parent").get("link"), T_origin, j, axis)
    poses = {"vehicle": np.eye(4)}

    def pose(link: str) -> np.ndarray:
        if link not in poses:
            parent, T_origin, j, axis = by_child[link]
            T_motion = np.eye(4)
            if j.get("type") == "revolute":
                T_motion[:3, :3] = Rotation.from_rotvec(axis * q[j.get("name")]).as_matrix()
            poses[link] = pose(parent) @ T_origin @ T_motion
        return poses[link]

    return {lk.get("name"): pose(lk.get("name")) for lk in root.findall("link")}


def _signed_distance(shape, T_vehicle_shape: np.ndarray, P_vehicle: np.ndarray) -> np.ndarray:
    """(N,) signed distance [m] of points to a box/cylinder/sphere (negative inside)."""
    P = transform_points(invert_T(T_vehicle_shape), np.atleast_2d(P_vehicle))
    if shape.kind == "sphere":
        return np.linalg.norm(P, axis=1) - shape.size[0]
    if shape.kind == "box":
        q = np.abs(P) - np.asarray(shape.size) / 2
    else:
        r, length = shape.size
        q = np.column_stack([np.linalg.norm(P[:, :2], axis=1) - r, np.abs(P[:, 2]) - length / 2])
    return np.linalg.norm(np.maximum(q, 0.0), axis=1) + np.minimum(q.max(axis=1), 0.0)


def _surface_samples(shape, T_vehicle_shape: np.ndarray) -> np.ndarray:
    """Points on the surface of a primitive (corners, rims, poles), in the vehicle frame."""
    if shape.kind == "box":
        g = np.array(np.meshgrid(*[[-0.5, 0.0, 0.5]] * 3)).reshape(3, -1).T
        P = g * np.asarray(shape.size)
    elif shape.kind == "cylinder":
        r, length = shape.size
        a = np.linspace(0, 2 * np.pi, 24, endpoint=False)
        P = np.vstack(
            [np.column_stack([r * np.cos(a), r * np.sin(a), np.full(24, z)]) for z in (-1, 0, 1)]
        )
        P[:, 2] *= length / 2
    else:
        d = Rotation.random(40, random_state=0).apply([1.0, 0.0, 0.0])
        P = d * shape.size[0]
    return transform_points(T_vehicle_shape, P)


def _project(T_vehicle_cam: np.ndarray, P_vehicle: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Plain pinhole projection (fx = fy = 1150, principal point at the image centre)."""
    P_cam = transform_points(invert_T(T_vehicle_cam), np.atleast_2d(P_vehicle))
    uv = FX * P_cam[:, :2] / P_cam[:, 2:3] + np.array([W / 2, H / 2])
    return uv, P_cam[:, 2]


def _in_image(uv: np.ndarray, z: np.ndarray, margin_px: float = 10.0) -> np.ndarray:
    inside_u = (uv[:, 0] >= margin_px) & (uv[:, 0] <= W - margin_px)
    inside_v = (uv[:, 1] >= margin_px) & (uv[:, 1] <= H - margin_px)
    return (z > 0.1) & inside_u & inside_v


def test_fk_at_zero_matches_the_design_numbers(robot: RobotModel) -> None:
    np.testing.assert_allclose(
        robot.T_vehicle_base, make_T(rot_z(np.pi), [0.85, 0, 0.4]), atol=1e-9
    )
    T_base_ee = robot.link_pose(np.zeros(7), "ee", frame="base")
    np.testing.assert_allclose(T_base_ee[:3, 3], [-0.15, 0.0, 1.27], atol=1e-9)
    np.testing.assert_allclose(T_base_ee[:3, :3], np.eye(3), atol=1e-9)  # approach = base z, down
    poses = robot.fk(np.zeros(7))
    z_base = [(invert_T(robot.T_vehicle_base) @ poses[lk])[2, 3] for lk in ARM_LINKS + ("ee",)]
    assert np.all(np.diff(z_base) > 0), "at q = 0 the arm hangs straight down, link after link"
    # the camera: left optical frame at (1.05, -0.14, 0.45), z pitched 50 deg down, x = starboard
    T = robot.T_vehicle_cam
    np.testing.assert_allclose(T[:3, 3], [1.05, -0.14, 0.45], atol=1e-9)
    np.testing.assert_allclose(T[:3, 0], [0, 1, 0], atol=1e-9)
    p = math.radians(50)
    np.testing.assert_allclose(T[:3, 2], [math.cos(p), 0, math.sin(p)], atol=1e-9)
    np.testing.assert_allclose(robot.T_base_cam, invert_T(robot.T_vehicle_base) @ T, atol=1e-12)


def test_fk_matches_a_hand_product_of_urdf_joint_transforms(robot: RobotModel) -> None:
    rng = np.random.default_rng(0)
    for _ in range(10):
        q_arm, q_fingers = _random_q(robot, rng)
        q = dict(zip(ARM_JOINT_NAMES + FINGER_JOINT_NAMES, np.r_[q_arm, q_fingers], strict=True))
        expected = _hand_fk(robot.urdf_path, q)
        got = robot.fk(q_arm, q_fingers)
        assert set(got) == set(expected)
        for link, T in expected.items():
            np.testing.assert_allclose(got[link], T, atol=1e-9, err_msg=link)


def test_jacobian_matches_finite_differences_of_fk(robot: RobotModel) -> None:
    rng = np.random.default_rng(1)
    h = 1e-6
    for link in ("ee", "arm_link_4", "finger_link_2"):
        for _ in range(5):
            q, _ = _random_q(robot, rng)
            J = robot.jacobian(q, frame=link)
            assert J.shape == (6, 7)
            J_fd = np.zeros((6, 7))
            for i in range(7):
                dq = np.zeros(7)
                dq[i] = h
                Tp = robot.link_pose(q + dq, link, frame="base")
                Tm = robot.link_pose(q - dq, link, frame="base")
                J_fd[:3, i] = (Tp[:3, 3] - Tm[:3, 3]) / (2 * h)
                J_fd[3:, i] = Rotation.from_matrix(Tp[:3, :3] @ Tm[:3, :3].T).as_rotvec() / (2 * h)
            np.testing.assert_allclose(J, J_fd, atol=1e-6, err_msg=link)
            R = robot.T_vehicle_base[:3, :3]
            J_v = robot.jacobian(q, frame=link, expressed_in="vehicle")
            np.testing.assert_allclose(J_v, np.vstack([R @ J[:3], R @ J[3:]]), atol=1e-12)
    assert np.all(robot.jacobian(Q_ARM_GRASP, frame="cam") == 0.0)


def test_shapes_are_primitives_on_every_arm_and_gripper_link(robot: RobotModel) -> None:
    shapes = robot.shapes()
    n_collision = len(ET.parse(robot.urdf_path).getroot().findall("link/collision"))
    assert len(shapes) == n_collision
    assert {s.kind for s in shapes} <= {"box", "cylinder", "sphere"}
    assert set(ARM_LINKS + GRIPPER_LINKS) <= {s.link for s in shapes}
    for shape, elem in zip(
        shapes, ET.parse(robot.urdf_path).getroot().iter("collision"), strict=True
    ):
        o = elem.find("origin")
        rpy = [float(v) for v in o.get("rpy").split()]
        R = Rotation.from_euler("xyz", rpy).as_matrix()
        xyz = [float(v) for v in o.get("xyz").split()]
        np.testing.assert_allclose(shape.T_link_shape, make_T(R, xyz), atol=1e-12)
    rng = np.random.default_rng(2)
    q_arm, q_fingers = _random_q(robot, rng)
    poses = robot.fk(q_arm, q_fingers)
    for s, T in robot.shape_poses(q_arm, q_fingers):
        np.testing.assert_allclose(T, poses[s.link] @ s.T_link_shape, atol=1e-12)


def test_collision_shapes_cover_visuals_with_a_margin(robot: RobotModel) -> None:
    q_arm, q_fingers = Q_ARM_GRASP, 0.5
    collisions = robot.shape_poses(q_arm, q_fingers)
    for v, T_v in robot.visual_poses(q_arm, q_fingers):
        if v.link not in ARM_LINKS + GRIPPER_LINKS:
            continue
        P = _surface_samples(v, T_v)
        d = np.min([_signed_distance(c, T_c, P) for c, T_c in collisions if c.link == v.link], 0)
        assert np.all(d <= -0.004), f"{v.link} {v.kind}: margin {-d.max() * 1000:.1f} mm < 4 mm"


def test_joint_origins_lie_inside_or_near_the_collision_shapes(robot: RobotModel) -> None:
    rng = np.random.default_rng(3)
    moving = [j for j in ET.parse(robot.urdf_path).getroot().iter("joint")]
    moving = [j for j in moving if j.find("child").get("link") in ARM_LINKS + GRIPPER_LINKS]
    assert len(moving) == 7 + 3 + 1  # arm joints, finger joints, the palm's fixed joint
    for _ in range(3):
        q_arm, q_fingers = _random_q(robot, rng)
        poses = robot.fk(q_arm, q_fingers)
        placed = robot.shape_poses(q_arm, q_fingers)
        for j in moving:
            links = (j.find("parent").get("link"), j.find("child").get("link"))
            p = poses[links[1]][:3, 3]
            d = min(_signed_distance(s, T, p)[0] for s, T in placed if s.link in links)
            assert d < 0.005, f"joint {j.get('name')} origin is {d * 1000:.0f} mm from its links"


def test_camera_sees_the_pipe_and_the_gripper_at_the_grasp(robot: RobotModel) -> None:
    poses = robot.fk(Q_ARM_GRASP, 0.0)
    p_ee = poses["ee"][:3, 3]
    # the pipe (radius 5 cm) lies across the heading 3 cm above the floor (on supports, as in
    # the pool trials), its axis at the grasp centre
    floor_z = p_ee[2] + 0.05 + 0.03
    assert 1.1 <= floor_z <= 1.6, "the pipe lies 1.1-1.6 m below the vehicle centre"
    assert np.all(_finger_tips(robot, Q_ARM_GRASP, 0.0)[:, 2] < floor_z), "open tips clear it"
    assert p_ee[0] > robot.T_vehicle_base[0, 3] + 0.3, "the pipe is forward of the arm base"
    s = np.linspace(-0.3, 0.3, 13)
    axis = np.column_stack([np.full_like(s, p_ee[0]), s, np.full_like(s, p_ee[2])])
    pipe = np.vstack([axis, axis - [0, 0, 0.05], axis - [0.05, 0, 0], axis + [0.05, 0, 0]])
    uv, z = _project(robot.T_vehicle_cam, pipe)
    assert np.all(_in_image(uv, z)), "the central 0.6 m of the pipe is in view"
    # the gripper: ee, the palm and the finger tips
    tips = _finger_tips(robot, Q_ARM_GRASP, 0.0)
    gripper = np.vstack([p_ee, poses["palm"][:3, 3], tips])
    uv, z = _project(robot.T_vehicle_cam, gripper)
    assert np.all(_in_image(uv, z)), f"gripper out of view: {uv}"
    # the elbow stays out of the image (no elbow-camera occlusion at this posture)
    uv, z = _project(robot.T_vehicle_cam, poses["arm_link_3"][:3, 3])
    assert not _in_image(uv, z, margin_px=0)[0]


def test_the_vehicle_body_stays_behind_the_camera(robot: RobotModel) -> None:
    T_cam_vehicle = invert_T(robot.T_vehicle_cam)
    for v, T in robot.visual_poses(np.zeros(7)):
        if v.link == "vehicle":
            z_cam = transform_points(T_cam_vehicle, _surface_samples(v, T))[:, 2]
            assert np.all(z_cam < -0.01), f"vehicle {v.kind} at {T[:3, 3]} is in front of the lens"


def test_limits_are_sane(robot: RobotModel) -> None:
    assert robot.arm_joint_names == ARM_JOINT_NAMES
    assert robot.finger_joint_names == FINGER_JOINT_NAMES
    assert not set(robot.arm_joint_names) & set(robot.finger_joint_names)
    assert robot.q_min.shape == robot.q_max.shape == robot.qdot_max.shape == (7,)
    assert np.all(robot.q_min < 0) and np.all(robot.q_max > 0)
    assert np.all(robot.q_max - robot.q_min < 2 * np.pi)
    assert np.any(robot.q_max - robot.q_min < 4.0), "some joints are clearly bounded"
    assert np.all((robot.qdot_max >= 0.3) & (robot.qdot_max <= 0.6))
    assert np.all((robot.q_min < Q_ARM_GRASP) & (Q_ARM_GRASP < robot.q_max))
    assert np.all(robot.finger_q_max >= Q_FINGERS_CLOSED)
    model = robot.pin_model
    assert all(model.inertias[i].mass > 0 for i in range(1, model.njoints))


def _finger_tips(robot: RobotModel, q_arm: np.ndarray, q_fingers: float) -> np.ndarray:
    """(3, 3) finger tips (ends of the distal visual boxes) in the vehicle frame [m]."""
    tips = [
        (T @ [0, 0, s.size[2] / 2, 1])[:3]
        for s, T in robot.visual_poses(q_arm, q_fingers)
        if s.link.startswith("finger_link") and s.T_link_shape[2, 3] > 0.1
    ]
    assert len(tips) == 3
    return np.array(tips)


def test_closing_the_fingers_moves_the_tips_onto_the_approach_axis(robot: RobotModel) -> None:
    def tips_ee(q_fingers: float) -> np.ndarray:
        T_ee_vehicle = invert_T(robot.link_pose(Q_ARM_GRASP, "ee", q_fingers=q_fingers))
        return transform_points(T_ee_vehicle, _finger_tips(robot, Q_ARM_GRASP, q_fingers))

    radius = {q: np.linalg.norm(tips_ee(q)[:, :2], axis=1) for q in (0.0, 0.6, Q_FINGERS_CLOSED)}
    assert np.all(radius[0.0] > 0.15), "open: a 10 cm pipe fits between the tips with room"
    assert np.all(radius[0.6] < radius[0.0])
    assert np.all(radius[Q_FINGERS_CLOSED] < 0.02), "closed: the tips meet at the axis"
    np.testing.assert_allclose(radius[0.0], radius[0.0][0], atol=1e-9)  # three alike fingers
    assert np.all(tips_ee(Q_FINGERS_CLOSED)[:, 2] > 0.05), "closed tips pass under a 5 cm pipe"
    np.testing.assert_allclose(robot.fk(Q_ARM_GRASP, 0.4)["ee"], robot.fk(Q_ARM_GRASP)["ee"])


def test_load_from_a_path_or_a_string(tmp_path: Path) -> None:
    assert default_urdf_path().is_file()
    copy = tmp_path / "copy.urdf"
    copy.write_text(default_urdf_path().read_text())
    r = RobotModel.load(str(copy))
    assert r.urdf_path == copy
    np.testing.assert_allclose(r.fk(Q_ARM_GRASP)["ee"], RobotModel.load(copy).fk(Q_ARM_GRASP)["ee"])


def test_bad_inputs_raise_model_error(robot: RobotModel) -> None:
    with pytest.raises(ModelError, match=r"expected 7 finite joint angles, shape \(7,\)"):
        robot.fk(np.zeros(6))
    with pytest.raises(ModelError, match=r"expected 7 finite joint angles"):
        robot.jacobian(np.full(7, np.nan))
    with pytest.raises(ModelError, match=r"q_fingers: expected a float or shape \(3,\)"):
        robot.fk(np.zeros(7), np.zeros(2))
    with pytest.raises(ModelError, match=r"unknown link 'elbow'; known links: .*'arm_link_3'"):
        robot.link_pose(np.zeros(7), "elbow")
    with pytest.raises(ModelError, match=r"unknown link 'tool0'; known links: .*'ee'"):
        robot.jacobian(np.zeros(7), frame="tool0")
    with pytest.raises(ModelError, match="frame: expected 'vehicle' or 'base', got 'world'"):
        robot.link_pose(np.zeros(7), "ee", frame="world")


def _broken(tmp_path: Path, old: str, new: str) -> Path:
    text = default_urdf_path().read_text()
    assert old in text
    p = tmp_path / "broken.urdf"
    p.write_text(text.replace(old, new, 1))
    return p


def test_missing_or_malformed_urdf_raises_model_error_naming_the_file(tmp_path: Path) -> None:
    with pytest.raises(ModelError, match=r"cannot read URDF .*nope\.urdf"):
        RobotModel.load(tmp_path / "nope.urdf")
    bad = tmp_path / "bad.urdf"
    bad.write_text("<robot name='x'><link name='vehicle'>")
    with pytest.raises(ModelError, match=r"URDF .*bad\.urdf is not well-formed XML"):
        RobotModel.load(bad)
    p = _broken(tmp_path, 'name="arm_joint_4"', 'name="arm_joint_4b"')
    with pytest.raises(ModelError, match=r"broken\.urdf: missing joints/links \['arm_joint_4'\]"):
        RobotModel.load(p)
    p = _broken(
        tmp_path,
        '<geometry><box size="1.3 0.9 0.8"/></geometry>\n    </collision>',
        '<geometry><mesh filename="hull.stl"/></geometry>\n    </collision>',
    )
    with pytest.raises(
        ModelError, match=r"broken\.urdf: link 'vehicle' <collision>.*got \['mesh'\]"
    ):
        RobotModel.load(p)
    p = _broken(
        tmp_path,
        '<link name="vehicle">',
        '<link name="world"/><joint name="w" type="fixed"><parent link="world"/>'
        '<child link="vehicle"/></joint><link name="vehicle">',
    )
    with pytest.raises(ModelError, match=r"'vehicle' must be the root link, joint 'w' moves it"):
        RobotModel.load(p)


def test_robot_model_is_robot_like():
    from pipevision.robot_protocol import RobotLike

    assert isinstance(RobotModel.load(), RobotLike)
    assert not isinstance(object(), RobotLike)
