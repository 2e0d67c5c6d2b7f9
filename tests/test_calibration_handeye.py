"""Hand-eye solvers: exact on noise-free data, labelling, refinement, the real Tabb data set."""

from __future__ import annotations

import glob

import numpy as np
import pytest
from conftest import SHARED_DATA, needs_shared
from scipy.spatial.transform import Rotation

from pipevision.calibration.arm_poses import load_pose_file
from pipevision.calibration.corners import Board, Detection, detect_files, symmetries
from pipevision.calibration.handeye import (
    HAND_EYE_METHODS,
    ROBOT_WORLD_METHODS,
    arm_motion,
    average_poses,
    calibrate_hand_eye,
    consistent_labels,
)
from pipevision.calibration.intrinsics import CalibConfig, board_pose, calibrate_camera
from pipevision.calibration.system_calib import (
    SystemConfig,
    calibrate_system,
    calibrate_system_files,
)
from pipevision.camera import CameraModel
from pipevision.errors import CalibrationError
from pipevision.transforms import invert_T, make_T, rotation_angle, transform_points

DATA = SHARED_DATA
TABB = DATA / "handeye_tabb1"
BOARD = Board(8, 6, 0.03)
CAM = CameraModel(640, 480, np.array([[600.0, 0, 320], [0, 600, 240], [0, 0, 1]]), np.zeros(5))


def _random_T(rng: np.random.Generator, scale: float = 0.3) -> np.ndarray:
    return make_T(Rotation.random(random_state=rng).as_matrix(), rng.normal(0, scale, 3))


def _problem(arrangement: str, n: int = 12, seed: int = 0):
    """Exact board poses C_i = Z H_i W for random arm poses (see handeye's formulation)."""
    rng = np.random.default_rng(seed)
    X, W = _random_T(rng), _random_T(rng)  # T_mount_cam, T_mount_board
    Ts = np.stack([_random_T(rng) for _ in range(n)])  # T_base_link
    H = arm_motion(Ts, arrangement)
    C = np.stack([invert_T(X) @ h @ W for h in H])
    return X, W, Ts, C


def test_average_poses_is_the_chordal_mean():
    rng = np.random.default_rng(1)
    T0 = _random_T(rng)
    d = Rotation.from_rotvec(rng.normal(0, 0.02, (20, 3)))
    Ts = np.stack([make_T((d[i] * Rotation.from_matrix(T0[:3, :3])).as_matrix(), T0[:3, 3])
                   for i in range(20)])  # fmt: skip
    # symmetric perturbations (+d and -d) average back to the centre exactly
    Ts_sym = np.concatenate([Ts, np.stack([make_T(
        (d[i].inv() * Rotation.from_matrix(T0[:3, :3])).as_matrix(), T0[:3, 3] + 0.01 * i)
        for i in range(20)])])  # fmt: skip
    mean = average_poses(Ts_sym)
    assert rotation_angle(mean[:3, :3], T0[:3, :3]) < 1e-4
    np.testing.assert_allclose(mean[:3, 3], T0[:3, 3] + 0.005 * np.arange(20).mean(), atol=1e-9)
    np.testing.assert_allclose(average_poses(np.stack([T0] * 3)), T0, atol=1e-12)


@pytest.mark.parametrize("arrangement", ["eye-to-hand", "eye-in-hand"])
@pytest.mark.parametrize("method", [*HAND_EYE_METHODS, *ROBOT_WORLD_METHODS])
def test_solvers_are_exact_without_noise(arrangement, method):
    X, W, Ts, C = _problem(arrangement)
    r = calibrate_hand_eye(C, Ts, arrangement, method)
    np.testing.assert_allclose(r.T_mount_cam, X, atol=1e-6)
    np.testing.assert_allclose(r.T_mount_board, W, atol=1e-6)
    assert r.board_error_m.max() < 1e-6 and not r.refined


def test_chain_with_a_known_board_mount_is_exact():
    X, W, Ts, C = _problem("eye-to-hand", seed=3)
    r = calibrate_hand_eye(C, Ts, "eye-to-hand", "chain", T_mount_board=W)
    np.testing.assert_allclose(r.T_mount_cam, X, atol=1e-9)
    with pytest.raises(CalibrationError, match="needs the board-to-wrist transform"):
        calibrate_hand_eye(C, Ts, "eye-to-hand", "chain")


def test_bad_inputs_are_rejected():
    _, _, Ts, C = _problem("eye-to-hand")
    with pytest.raises(CalibrationError, match="at least 3 views"):
        calibrate_hand_eye(C[:2], Ts[:2])
    with pytest.raises(CalibrationError, match="matching"):
        calibrate_hand_eye(C[:5], Ts[:6])
    with pytest.raises(CalibrationError, match="arrangement"):
        calibrate_hand_eye(C, Ts, "eye-on-table")
    with pytest.raises(CalibrationError, match="unknown hand-eye method"):
        calibrate_hand_eye(C, Ts, "eye-to-hand", "magic")


def test_a_solver_without_an_answer_names_the_likely_cause(monkeypatch):
    """#161: joints in degrees made OpenCV return NaN and the averaging SVD fail (exit 70)."""
    import cv2

    _, _, Ts, C = _problem("eye-to-hand")
    nan = (np.full((3, 3), np.nan), np.zeros((3, 1)))
    monkeypatch.setattr(cv2, "calibrateHandEye", lambda *a, **k: nan)
    with pytest.raises(CalibrationError, match="found no answer.*joint angles in degrees.*radians"):
        calibrate_hand_eye(C, Ts, "eye-to-hand", "park")
    monkeypatch.setattr(cv2, "calibrateRobotWorldHandEye", lambda *a, **k: (*nan, *nan))
    with pytest.raises(CalibrationError, match="non-finite answer.*degrees"):
        calibrate_hand_eye(C, Ts, "eye-to-hand", "shah")


@pytest.mark.parametrize("seed", range(3))
def test_consistent_labels_undo_random_flips(seed):
    _, _, Ts, C = _problem("eye-to-hand", n=15, seed=seed)
    syms = symmetries(BOARD)
    rng = np.random.default_rng(seed)
    flips = rng.integers(0, 2, len(C))
    C_seen = np.stack([c @ syms[f].T_board_board for c, f in zip(C, flips, strict=True)])
    labels = consistent_labels(C_seen, Ts, BOARD)
    # after relabelling all views agree, up to one symmetry common to all of them
    fixed = [c @ syms[k].T_board_board for c, k in zip(C_seen, labels, strict=True)]
    common = [invert_T(c) @ f for c, f in zip(C, fixed, strict=True)]
    for G in common:
        np.testing.assert_allclose(G, common[0], atol=1e-9)


def test_refinement_on_noisy_corners_beats_the_closed_form():
    rng = np.random.default_rng(5)
    X = make_T(Rotation.from_euler("xyz", [100, 5, -80], degrees=True).as_matrix(), [0.8, 0.1, 0.4])
    W = make_T(Rotation.from_euler("xyz", [10, 170, 0], degrees=True).as_matrix(), [0.02, 0, 0.2])
    obj = BOARD.object_points()
    centre = obj.mean(axis=0)
    Ts, C, corners = [], [], []
    for _ in range(30):
        # the board in view (0.5-0.9 m, tilted up to ~30 deg), the wrist pose that puts it there
        R = Rotation.from_rotvec(rng.normal(0, 0.3, 3)).as_matrix()
        c = np.array([rng.uniform(-0.1, 0.1), rng.uniform(-0.08, 0.08), rng.uniform(0.5, 0.9)])
        C_true = make_T(R, c - R @ centre)
        Ts.append(X @ C_true @ invert_T(W))
        uv = CAM.project(transform_points(C_true, obj)) + rng.normal(0, 0.3, (len(obj), 2))
        corners.append(uv)
        det = Detection("", uv.astype(np.float32), (640, 480), "classic")
        C.append(board_pose(det, BOARD, CAM))
    Ts_a, C_a = np.array(Ts), np.array(C)
    raw = calibrate_hand_eye(C_a, Ts_a, "eye-to-hand", "park", None, CAM, BOARD, corners, False)
    fine = calibrate_hand_eye(C_a, Ts_a, "eye-to-hand", "park", None, CAM, BOARD, corners)
    e_raw = np.linalg.norm(raw.T_mount_cam[:3, 3] - X[:3, 3])
    e_fine = np.linalg.norm(fine.T_mount_cam[:3, 3] - X[:3, 3])
    assert fine.refined and e_fine < e_raw and e_fine < 0.001
    assert rotation_angle(fine.T_mount_cam[:3, :3], X[:3, :3]) < np.radians(0.05)
    assert np.all(np.isfinite(fine.std_t_m)) and fine.std_t_m.max() < 0.003
    assert np.median(fine.reprojection_rms_px) < np.median(raw.reprojection_rms_px)
    # 0.3 px per coordinate is 0.42 px per corner: the fit is at the noise floor
    assert np.median(fine.reprojection_rms_px) == pytest.approx(0.3 * np.sqrt(2), rel=0.15)


needs_tabb = needs_shared(TABB)


@needs_tabb
def test_tabb_result_does_not_depend_on_how_the_corners_were_labelled():
    board = Board(8, 6, 0.0285)
    images = sorted(glob.glob(str(TABB / "image*.png")))[:15]
    Ts = load_pose_file(TABB / "robot_cali.txt", "T_gripper_base", "mm")[:15]
    dets = [d for d in detect_files(images, board, progress=False) if d is not None]
    cam = calibrate_camera(dets, board, CalibConfig()).camera
    cfg = SystemConfig(arrangement="eye-in-hand", refine=False)
    ref, _, _ = calibrate_system(dets, Ts, board, cam, cfg)
    flips = np.random.default_rng(0).integers(0, 2, len(dets))
    flipped = [d.relabelled(symmetries(board)[f]) for d, f in zip(dets, flips, strict=True)]
    got, _, _ = calibrate_system(flipped, Ts, board, cam, cfg)
    np.testing.assert_allclose(got.T_mount_cam, ref.T_mount_cam, atol=1e-6)
    np.testing.assert_allclose(got.board_error_m, ref.board_error_m, atol=1e-5)  # 10 um


@needs_tabb
def test_tabb_eye_in_hand_board_is_consistent_in_the_base():
    images = sorted(glob.glob(str(TABB / "image*.png")))
    Ts = load_pose_file(TABB / "robot_cali.txt", "T_gripper_base", "mm")
    cal = calibrate_system_files(
        images, Ts, Board(8, 6, 0.0285), SystemConfig(arrangement="eye-in-hand"), progress=False
    )
    r = cal.result
    assert len(cal.paths) == 30 and not cal.skipped
    assert cal.intrinsics_rms_px is not None and cal.intrinsics_rms_px < 0.3
    assert np.median(r.board_error_m) < 0.010
    assert np.median(r.board_spread_m) < 0.010
    # the camera sits a few cm from the gripper flange (SOURCE.md: 26-31 mm with 88 images)
    assert 0.01 < np.linalg.norm(r.T_mount_cam[:3, 3]) < 0.08
    for name in ("tsai", "park", "shah"):
        assert cal.alternatives[name]["median_board_error_m"] < 0.010
