"""Stereo calibration: pairing, accuracy on known truth, outliers, real OpenCV images, files."""

from __future__ import annotations

import glob
import json
import shutil

import cv2
import numpy as np
import pytest
from conftest import SHARED_DATA, needs_shared

from pipevision.calib_files import load_kalibr, load_stereo
from pipevision.calibration.board_images import (
    BoardImager,
    SyntheticSetConfig,
    board_views,
    write_board_stereo_set,
)
from pipevision.calibration.corners import Board
from pipevision.calibration.intrinsics import CalibConfig, outlier_views
from pipevision.calibration.stereo_calib import calibrate_stereo_files, pair_files
from pipevision.calibration.workflow import run_stereo
from pipevision.camera import CameraModel
from pipevision.errors import CalibrationError
from pipevision.stereo import StereoRig
from pipevision.transforms import make_T, rot_y, rotation_angle

DATA = SHARED_DATA
OPENCV = DATA / "opencv_stereo"
CFG = SyntheticSetConfig(cols=9, rows=6, square_m=0.03, range_m=(0.35, 0.55), max_tilt_deg=45)
BOARD = Board(9, 6, 0.03)


def _rig() -> StereoRig:
    left = CameraModel(
        400, 300, np.array([[380.0, 0, 201.5], [0, 381.0, 148.2], [0, 0, 1]]),
        [-0.21, 0.09, 0.0008, -0.0004, 0.0], "plumb_bob", "left",
    )  # fmt: skip
    right = CameraModel(
        400, 300, np.array([[383.0, 0, 197.1], [0, 383.5, 152.4], [0, 0, 1]]),
        [-0.19, 0.07, -0.0005, 0.0006, 0.0], "plumb_bob", "right",
    )  # fmt: skip
    return StereoRig(left, right, make_T(rot_y(np.radians(-1.5)), [-0.12, 0.002, 0.001]))


@pytest.fixture(scope="module")
def synthetic(tmp_path_factory):
    """12 stereo views of a 9x6 board with a known rig, written as PNGs."""
    rig = _rig()
    rng = np.random.default_rng(7)
    Ts = board_views(rig, CFG, 12, rng)
    folder = tmp_path_factory.mktemp("stereo_set")
    left, right = write_board_stereo_set(rig, Ts, CFG, folder, rng)
    return rig, Ts, folder, left, right


def test_pair_files_matches_names_and_names_the_lonely_ones():
    left = ["/a/left03.png", "/a/left01.png", "/a/left02.png"]
    right = ["/b/right01.png", "/b/right02.png", "/b/right03.png"]
    assert pair_files(left, right)[0] == ("/a/left01.png", "/b/right01.png")
    with pytest.raises(CalibrationError, match=r"without a partner: /a/left03\.png"):
        pair_files(left, right[:2])
    with pytest.raises(CalibrationError, match="3 left images but 2 right images"):
        pair_files(["l_a.png", "l_b.png", "l_c.png"], ["r_x.png", "r_y.png"])
    with pytest.raises(CalibrationError, match="no images"):
        pair_files([], right)


def test_outlier_views_flags_only_views_far_above_the_rest():
    e = np.array([0.20, 0.22, 0.19, 0.21, 0.23, 0.20, 0.95])
    assert outlier_views(e, CalibConfig()).tolist() == [6]
    assert outlier_views(e[:-1], CalibConfig()).size == 0


def test_synthetic_truth_is_recovered(synthetic):
    rig, _, _, left, right = synthetic
    cal = calibrate_stereo_files(left, right, BOARD, CalibConfig(), progress=False)
    assert len(cal.pairs) == 12 and not cal.skipped
    for est, true in ((cal.rig.left, rig.left), (cal.rig.right, rig.right)):
        np.testing.assert_allclose([est.fx, est.fy], [true.fx, true.fy], rtol=0.005)
        np.testing.assert_allclose([est.cx, est.cy], [true.cx, true.cy], atol=0.005 * 400)
    dt = cal.rig.T_right_left[:3, 3] - rig.T_right_left[:3, 3]
    assert np.linalg.norm(dt) < 0.002
    dR = rotation_angle(cal.rig.T_right_left[:3, :3], rig.T_right_left[:3, :3])
    assert np.degrees(dR) < 0.1
    assert cal.rms_px < 0.2


def test_a_corrupted_pair_is_reported_and_dropped(synthetic, tmp_path):
    rig, Ts, folder, left, right = synthetic
    bad = tmp_path / "right_03.png"  # the board moved 1 cm, in the right image only
    T = rig.T_right_left @ make_T(np.eye(3), [0.01, 0.0, 0.0]) @ Ts[3]
    cv2.imwrite(str(bad), BoardImager(rig.right, 2).image(9, 6, 0.03, T))
    right = [str(bad) if p.endswith("right_03.png") else p for p in right]
    kept = calibrate_stereo_files(left, right, BOARD, CalibConfig(), progress=False)
    assert [r for _, r in kept.outliers] == [str(bad)] and not kept.dropped
    dropped = calibrate_stereo_files(
        left, right, BOARD, CalibConfig(drop_outliers=True), progress=False
    )
    assert [r for _, r in dropped.dropped] == [str(bad)] and len(dropped.pairs) == 11
    err = np.linalg.norm(dropped.rig.T_right_left[:3, 3] - rig.T_right_left[:3, 3])
    assert err < 0.002 and dropped.rms_px < kept.rms_px


def test_pairs_without_the_board_in_both_images_are_listed_and_skipped(synthetic, tmp_path):
    _, _, _, left, right = synthetic
    blank = tmp_path / "right_04.png"
    cv2.imwrite(str(blank), np.full((300, 400), 120, np.uint8))
    right = [str(blank) if p.endswith("right_04.png") else p for p in right]
    cal = calibrate_stereo_files(left, right, BOARD, CalibConfig(), progress=False)
    assert len(cal.pairs) == 11
    assert [(lp[-11:], rp, why) for lp, rp, why in cal.skipped] == [
        ("left_04.png", str(blank), "no 9x6 board found in right")
    ]


def test_too_few_views_and_a_wrong_pattern_are_clear_errors(synthetic):
    _, _, _, left, right = synthetic
    with pytest.raises(CalibrationError, match="only 3 of 3 pairs .* at least 6 needed"):
        calibrate_stereo_files(left[:3], right[:3], BOARD, CalibConfig(), progress=False)
    with pytest.raises(CalibrationError, match="8x5 inner-corner board was not found in any"):
        calibrate_stereo_files(left, right, Board(8, 5, 0.03), CalibConfig(), progress=False)


def test_run_stereo_writes_a_folder_that_loads_back(synthetic, tmp_path):
    _, _, folder, _, _ = synthetic
    out = tmp_path / "calib"
    cal, summary = run_stereo(
        str(folder / "left_*.png"), str(folder / "right_*.png"), BOARD, out, progress=False
    )
    for name in ("left.yaml", "right.yaml", "camchain.yaml", "report.json",
                 "per_view_error.png", "coverage_left.png", "coverage_right.png"):  # fmt: skip
        assert (out / name).is_file(), name
    ros = load_stereo(out)
    np.testing.assert_allclose(ros.left.K, cal.rig.left.K, rtol=1e-9)
    np.testing.assert_allclose(ros.T_right_left, cal.rig.T_right_left, atol=1e-6)
    kalibr = load_kalibr(out / "camchain.yaml")
    np.testing.assert_allclose(kalibr.T_right_left, cal.rig.T_right_left, atol=1e-9)
    doc = json.loads((out / "report.json").read_text())
    assert len(doc["pairs"]) == 12 and doc["stereo_rms_px"] == pytest.approx(cal.rms_px)
    assert "12 of 12 pairs used" in summary and "stereo RMS" in summary
    assert [p.name for p in tmp_path.iterdir()] == ["calib"]  # no staging folder left


def test_rational_model_writes_no_camchain_and_says_why(synthetic, tmp_path):
    _, _, folder, _, _ = synthetic
    cfg = CalibConfig(distortion_model="rational_polynomial")
    cal, summary = run_stereo(
        str(folder / "left_*.png"), str(folder / "right_*.png"), BOARD, tmp_path / "c", cfg,
        progress=False,
    )  # fmt: skip
    assert cal.rig.left.D.size == 8
    assert not (tmp_path / "c" / "camchain.yaml").exists()
    assert "camchain.yaml not written" in summary
    assert load_stereo(tmp_path / "c").left.distortion_model == "rational_polynomial"


def test_a_failed_run_writes_nothing(synthetic, tmp_path):
    _, _, folder, _, _ = synthetic
    half = tmp_path / "half"
    half.mkdir()
    for p in sorted(folder.glob("right_*.png"))[:5]:
        shutil.copy(p, half / p.name)
    out = tmp_path / "out"
    with pytest.raises(CalibrationError, match="12 left and 5 right images; without a partner"):
        run_stereo(str(folder / "left_*.png"), str(half / "*.png"), BOARD, out, progress=False)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["half"]


needs_opencv = needs_shared(OPENCV)


def _opencv(config: CalibConfig):
    return calibrate_stereo_files(
        glob.glob(str(OPENCV / "left*.jpg")),
        glob.glob(str(OPENCV / "right*.jpg")),
        Board(9, 6, 1.0),
        config,
        progress=False,
    )


@needs_opencv
def test_opencv_reference_run_is_reproduced():
    """OpenCV's procedure (11 px sub-pixel window, 5 coefficients): stereo RMS ~0.445 px."""
    cal = _opencv(CalibConfig(subpix_window_px=11, check_grid=False, fix_k3=False))
    assert len(cal.pairs) == 13 and not cal.skipped
    assert cal.rms_px == pytest.approx(0.445, rel=0.05)
    assert cal.rig.baseline == pytest.approx(3.34, rel=0.01)
    assert cal.rig.left.fx == pytest.approx(535.7, rel=0.005)


@needs_opencv
def test_opencv_images_with_the_default_detector():
    """Per-view windows and the grid repair fit better than the reference, same geometry."""
    cal = _opencv(CalibConfig())
    assert len(cal.pairs) == 13 and not cal.skipped and not cal.outliers
    assert cal.rms_px < 0.445
    assert cal.rig.baseline == pytest.approx(3.34, rel=0.01)


def _opencv_lefts() -> list[str]:
    return sorted(glob.glob(str(OPENCV / "left*.jpg")))


@needs_opencv
def test_left_images_passed_as_both_left_and_right_are_refused(tmp_path):
    lefts = _opencv_lefts()
    with pytest.raises(CalibrationError, match="13 of 13 pairs have identical left and right"):
        calibrate_stereo_files(lefts, lefts, Board(9, 6, 0.025), progress=False)
    out = tmp_path / "out"
    with pytest.raises(CalibrationError, match="left01.jpg = .*left01.jpg"):
        run_stereo(str(OPENCV / "left*.jpg"), str(OPENCV / "left*.jpg"), BOARD, out, progress=False)
    assert not out.exists()


@needs_opencv
def test_copied_left_images_as_right_are_refused(tmp_path):
    lefts = _opencv_lefts()
    rights = []
    for p in lefts:
        dst = tmp_path / p.split("/")[-1].replace("left", "right")
        shutil.copy(p, dst)
        rights.append(str(dst))
    with pytest.raises(CalibrationError, match="identical left and right images") as err:
        calibrate_stereo_files(lefts, rights, Board(9, 6, 0.025), progress=False)
    assert str(tmp_path / "right01.jpg") in str(err.value)


@needs_opencv
def test_re_encoded_left_images_as_right_give_a_sub_millimetre_baseline_error(tmp_path):
    """Not byte-identical (PNG copies of the JPEGs): the calibrated baseline catches them."""
    lefts = _opencv_lefts()[:8]
    rights = []
    for p in lefts:
        dst = tmp_path / p.split("/")[-1].replace("left", "right").replace(".jpg", ".png")
        cv2.imwrite(str(dst), cv2.imread(p))
        rights.append(str(dst))
    with pytest.raises(CalibrationError, match=r"baseline is .* mm, below 1 mm") as err:
        calibrate_stereo_files(lefts, rights, Board(9, 6, 0.025), progress=False)
    assert "nearly identical views" in str(err.value) and "left01.jpg" in str(err.value)
