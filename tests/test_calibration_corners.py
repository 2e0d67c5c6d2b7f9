"""Checkerboard corner detection: grid layout, symmetries, sub-pixel accuracy, repair, I/O."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from pipevision.calibration.board_images import BoardImager
from pipevision.calibration.corners import (
    Board,
    Detection,
    align_to,
    detect_files,
    find_corners,
    grid_consistent,
    grid_prediction,
    repair_corners,
    symmetries,
)
from pipevision.calibration.intrinsics import pose_matrix
from pipevision.camera import CameraModel
from pipevision.errors import CalibrationError, ImageError
from pipevision.transforms import make_T, rot_x, rot_y, rot_z, transform_points

BOARD = Board(9, 6, 0.03)
CAM = CameraModel(
    320, 240, np.array([[300.0, 0, 161.2], [0, 301.0, 118.7], [0, 0, 1]]),
    [-0.18, 0.06, 0.001, -0.0005, 0.0], "plumb_bob", "test",
)  # fmt: skip


@pytest.fixture(scope="module")
def imager() -> BoardImager:
    return BoardImager(CAM, supersample=3)


def _pose(i: int) -> np.ndarray:
    rng = np.random.default_rng(i)
    R = rot_x(rng.uniform(-0.4, 0.4)) @ rot_y(rng.uniform(-0.4, 0.4)) @ rot_z(rng.uniform(-1, 1))
    centre = np.array([4 * 0.03, 2.5 * 0.03, 0.0])
    c = np.array([rng.uniform(-0.04, 0.04), rng.uniform(-0.03, 0.03), rng.uniform(0.45, 0.6)])
    return make_T(R, c - R @ centre)


def _truth(T_cam_board: np.ndarray) -> np.ndarray:
    return CAM.project(transform_points(T_cam_board, BOARD.object_points()))


def _aligned_error(corners: np.ndarray, truth: np.ndarray) -> float:
    """RMS error [px] of the corners under the grid labelling that matches the truth best."""
    errs = [np.sqrt(np.mean(np.sum((corners[s.perm] - truth) ** 2, 1))) for s in symmetries(BOARD)]
    return float(min(errs))


def test_board_parse_and_validation():
    b = Board.parse("9x6", 0.025)
    assert (b.cols, b.rows, b.square_m, b.n_corners) == (9, 6, 0.025, 54)
    with pytest.raises(CalibrationError, match="COLSxROWS"):
        Board.parse("9-6", 0.025)
    with pytest.raises(CalibrationError, match="at least 2x2"):
        Board(1, 6, 0.02)
    with pytest.raises(CalibrationError, match="positive"):
        Board(9, 6, 0.0)


def test_object_points_run_along_rows_first():
    P = BOARD.object_points()
    assert P.shape == (54, 3) and P.dtype == np.float32
    np.testing.assert_allclose(P[1] - P[0], [0.03, 0, 0], atol=1e-7)
    np.testing.assert_allclose(P[9] - P[0], [0, 0.03, 0], atol=1e-7)
    np.testing.assert_allclose(P[-1], [8 * 0.03, 5 * 0.03, 0], atol=1e-7)


@pytest.mark.parametrize("board", [Board(9, 6, 0.03), Board(8, 6, 0.02), Board(5, 5, 0.04)])
def test_symmetries_map_the_grid_onto_itself(board):
    syms = symmetries(board)
    assert len(syms) == (4 if board.cols == board.rows else 2)
    P = board.object_points().astype(float)
    for s in syms:
        # relabelled corner k sits where the transformed old corner k was
        np.testing.assert_allclose(P[s.perm], transform_points(s.T_board_board, P), atol=1e-6)
        assert sorted(s.perm.tolist()) == list(range(board.n_corners))


def test_symmetry_changes_the_pnp_pose_as_documented():
    T = _pose(3)
    uv = _truth(T).astype(np.float32)
    obj = BOARD.object_points()
    for s in symmetries(BOARD):
        ok, r, t = cv2.solvePnP(obj, uv[s.perm], CAM.K, CAM.D, flags=cv2.SOLVEPNP_IPPE)
        r, t = cv2.solvePnPRefineLM(obj, uv[s.perm], CAM.K, CAM.D, r, t)
        np.testing.assert_allclose(pose_matrix(r, t), T @ s.T_board_board, atol=1e-6)


@pytest.mark.parametrize("seed", range(4))
def test_find_corners_is_subpixel_accurate(imager, seed):
    T = _pose(seed)
    gray = imager.image(9, 6, 0.03, T, np.random.default_rng(seed))
    det = find_corners(gray, BOARD, "view.png")
    assert det is not None and det.image_size == (320, 240) and det.path == "view.png"
    assert _aligned_error(det.corners, _truth(T)) < 0.1


def test_find_corners_returns_none_for_a_wrong_pattern(imager):
    gray = imager.image(9, 6, 0.03, _pose(0), np.random.default_rng(0))
    assert find_corners(gray, Board(7, 5, 0.03)) is None
    assert find_corners(np.full((240, 320), 128, np.uint8), BOARD) is None


def test_repair_moves_strayed_corners_back(imager):
    T = _pose(1)
    gray = imager.image(9, 6, 0.03, T, np.random.default_rng(1))
    truth = _truth(T).astype(np.float32)
    bad = truth.copy()
    bad[[0, 9, 18]] += np.array([7.0, -6.0], np.float32)  # a column settled on a shadow
    assert not grid_consistent(bad, BOARD)
    _, keep = grid_prediction(bad, BOARD)
    assert set(np.flatnonzero(~keep)) == {0, 9, 18}
    fixed = repair_corners(gray, bad, BOARD, win=8)
    assert grid_consistent(fixed, BOARD)
    np.testing.assert_allclose(fixed[[0, 9, 18]], truth[[0, 9, 18]], atol=0.15)
    np.testing.assert_array_equal(fixed[1:9], bad[1:9])  # good corners untouched


def test_align_to_undoes_a_reversed_labelling(imager):
    T = _pose(2)
    gray = imager.image(9, 6, 0.03, T, np.random.default_rng(2))
    ref = find_corners(gray, BOARD)
    assert ref is not None
    flipped = Detection("r.png", ref.corners[::-1].copy(), ref.image_size, ref.method)
    np.testing.assert_array_equal(align_to(flipped, ref, BOARD).corners, ref.corners)
    np.testing.assert_array_equal(align_to(ref, ref, BOARD).corners, ref.corners)


def test_detect_files_names_every_unreadable_image(tmp_path, imager):
    good = tmp_path / "good.png"
    cv2.imwrite(str(good), imager.image(9, 6, 0.03, _pose(0)))
    (tmp_path / "broken.png").write_bytes(b"not a png")
    with pytest.raises(ImageError, match=r"2 of 3 images cannot be read: .*broken\.png.*gone\.png"):
        detect_files([good, tmp_path / "broken.png", tmp_path / "gone.png"], BOARD, progress=False)


def test_parallel_detection_equals_serial(tmp_path, imager):
    paths = []
    for i in range(16):
        p = tmp_path / f"img{i:02d}.png"
        img = imager.image(9, 6, 0.03, _pose(i), np.random.default_rng(i))
        if i == 5:
            img[:] = 128  # one image without a board
        cv2.imwrite(str(p), img)
        paths.append(p)
    serial = detect_files(paths, BOARD, workers=1, progress=False)
    parallel = detect_files(paths, BOARD, workers=2, progress=False)
    assert serial[5] is None and parallel[5] is None
    for a, b in zip(serial, parallel, strict=True):
        if a is not None:
            assert b is not None
            np.testing.assert_array_equal(a.corners, b.corners)
