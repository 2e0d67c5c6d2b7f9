"""System extrinsics: arm pose files, and the camera in the arm base from a board on the wrist."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from pipevision.calib_files import load_system_extrinsics, save_stereo
from pipevision.calibration.arm_poses import (
    load_joint_states,
    load_pose_file,
    match_joint_states,
)
from pipevision.calibration.board_images import BoardImager, SyntheticSetConfig
from pipevision.calibration.corners import Board
from pipevision.calibration.system_calib import SystemConfig
from pipevision.calibration.workflow import ArmInput, run_system
from pipevision.errors import CalibrationError, ConfigError
from pipevision.robot import RobotModel
from pipevision.sim.render.calibration_set import board_mount as mount
from pipevision.sim.render.calibration_set import plan_arm_poses
from pipevision.stereo import StereoRig
from pipevision.transforms import invert_T, make_T, rot_z, rotation_angle

CFG = SyntheticSetConfig(n_views=10)
BOARD = Board(CFG.cols, CFG.rows, CFG.square_m)


def test_joint_states_from_csv_and_yaml(tmp_path):
    csv = tmp_path / "joints.csv"
    csv.write_text("image,a,b,c\nimg_00.png,0.1,0.2,0.3\nsub/img_01.png,1,2,3\n")
    states = load_joint_states(csv, n_joints=3)
    np.testing.assert_allclose(states["img_01.png"], [1, 2, 3])
    yml = tmp_path / "joints.yaml"
    yml.write_text("img_00.png: [0.1, 0.2, 0.3]\n")
    np.testing.assert_allclose(load_joint_states(yml, n_joints=3)["img_00.png"], [0.1, 0.2, 0.3])
    got = match_joint_states(["/x/img_01.png", "/x/img_00.png"], states, "joints.csv")
    np.testing.assert_allclose(got[1], [0.1, 0.2, 0.3])
    with pytest.raises(CalibrationError, match=r"no joint state for 1 of 2 images: /x/img_09\.png"):
        match_joint_states(["/x/img_09.png", "/x/img_00.png"], states, "joints.csv")


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("q1,q2,q3\n1,2,3\n", "header starting with 'image'"),
        ("image,q1,q2,q3\na.png,1,2\n", r"joints.csv:2: expected 3 joint values, got 2"),
        ("image,q1,q2,q3\na.png,1,x,3\n", "not numbers"),
        ("image,q1,q2,q3\n", "no joint states"),
        (
            "image,q1,q2,q3\na.png,0,45,-90\n",
            r"must be radians; those of a.png reach 90 rad.*degrees",
        ),
    ],
)
def test_bad_joint_files_say_what_is_wrong(tmp_path, text, match):
    path = tmp_path / "joints.csv"
    path.write_text(text)
    with pytest.raises(CalibrationError, match=match):
        load_joint_states(path, n_joints=3)


def test_pose_file_units_conventions_and_count(tmp_path):
    T = make_T(rot_z(0.3), [100.0, -20.0, 5.0])  # mm
    body = "\n".join(" ".join(f"{x:.9f}" for x in row) for row in T)
    path = tmp_path / "poses.txt"
    path.write_text(f"2\n{body}\n\n{body}\n")
    Ts = load_pose_file(path, "T_base_gripper", "mm")
    assert Ts.shape == (2, 4, 4)
    np.testing.assert_allclose(Ts[0][:3, 3], [0.1, -0.02, 0.005])
    inv = load_pose_file(path, "T_gripper_base", "mm")
    np.testing.assert_allclose(inv[1] @ Ts[1], np.eye(4), atol=1e-9)
    path.write_text(body)  # no count line
    assert load_pose_file(path, "T_base_gripper").shape == (1, 4, 4)
    path.write_text("1 2 3")
    with pytest.raises(CalibrationError, match="16 numbers per 4x4 pose, got 3"):
        load_pose_file(path, "T_base_gripper")
    with pytest.raises(CalibrationError, match="convention"):
        load_pose_file(path, "T_gripper_world")


@pytest.fixture(scope="module")
def eye_to_hand_set(tmp_path_factory):
    """Left-camera images of the wrist board at planned arm poses (exact images, no arm)."""
    robot = RobotModel.load()
    from pipevision.calib_files import load_stereo
    from pipevision.sim.render.files import DEFAULT_CALIB

    rig: StereoRig = load_stereo(DEFAULT_CALIB).scaled(0.5)
    qs = plan_arm_poses(robot, rig, CFG, CFG.n_views, np.random.default_rng(3))
    assert len(qs) == CFG.n_views
    folder = tmp_path_factory.mktemp("system_set")
    imager = BoardImager(rig.left, supersample=2)
    T_link_board = mount(CFG)
    rng = np.random.default_rng(4)
    rows = ["image," + ",".join(f"q{j + 1}" for j in range(7))]
    for i, q in enumerate(qs):
        T_cam_board = invert_T(robot.T_base_cam) @ robot.link_pose(q, "arm_link_7", "base")
        img = imager.image(CFG.cols, CFG.rows, CFG.square_m, T_cam_board @ T_link_board, rng)
        cv2.imwrite(str(folder / f"view_{i:02d}.png"), img)
        rows.append(f"view_{i:02d}.png," + ",".join(repr(float(x)) for x in q))
    (folder / "joints.csv").write_text("\n".join(rows) + "\n")
    np.savetxt(folder / "board.txt", T_link_board)
    save_stereo(rig, folder / "calib")
    return robot, folder


@pytest.mark.parametrize("method", ["chain", "park", "shah"])
def test_eye_to_hand_truth_is_recovered(eye_to_hand_set, tmp_path, method):
    robot, folder = eye_to_hand_set
    out = tmp_path / "sys"
    cal, summary = run_system(
        str(folder / "view_*.png"),
        ArmInput(joints=str(folder / "joints.csv")),
        BOARD,
        out,
        SystemConfig(method=method),
        calib=str(folder / "calib"),
        board_transform=str(folder / "board.txt") if method == "chain" else None,
        progress=False,
    )
    ext = load_system_extrinsics(out / "system_extrinsics.yaml")
    for est, true in ((ext.T_base_cam, robot.T_base_cam), (ext.T_vehicle_cam, robot.T_vehicle_cam)):
        assert np.linalg.norm(est[:3, 3] - true[:3, 3]) < 0.002
        assert np.degrees(rotation_angle(est[:3, :3], true[:3, :3])) < 0.1
    assert np.median(cal.result.board_error_m) < 0.001
    doc = json.loads((out / "report.json").read_text())
    assert len(doc["views"]) == CFG.n_views and doc["method"] == method
    assert "board centre error over views" in summary


def test_system_input_errors_are_clear(eye_to_hand_set, tmp_path):
    _, folder = eye_to_hand_set
    out = tmp_path / "sys"
    joints = ArmInput(joints=str(folder / "joints.csv"))
    with pytest.raises(CalibrationError, match="needs the board-to-wrist transform"):
        run_system(str(folder / "view_*.png"), joints, BOARD, out, SystemConfig(method="chain"),
                   calib=str(folder / "calib"), progress=False)  # fmt: skip
    with pytest.raises(ConfigError, match="exactly one of --joints FILE and --poses FILE"):
        run_system(str(folder / "view_*.png"), ArmInput(), BOARD, out, progress=False)
    with pytest.raises(CalibrationError, match=r"no calibration images match"):
        run_system(str(folder / "nothing_*.png"), joints, BOARD, out, progress=False)
    poses = tmp_path / "poses.txt"
    np.savetxt(poses, np.eye(4))
    with pytest.raises(CalibrationError, match="10 images but 1 arm poses"):
        run_system(str(folder / "view_*.png"), ArmInput(poses=str(poses)), BOARD, out,
                   calib=str(folder / "calib"), progress=False)  # fmt: skip
    with pytest.raises(CalibrationError, match=r"found in 0 of 10 images"):
        run_system(str(folder / "view_*.png"), joints, Board(11, 8, 0.04), out,
                   calib=str(folder / "calib"), progress=False)  # fmt: skip
    assert not out.exists() and [p.name for p in tmp_path.iterdir()] == ["poses.txt"]
