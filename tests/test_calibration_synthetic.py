"""Rendered in-water calibration sets (board on the wrist, arm moving) against their truth."""

from __future__ import annotations

import glob

import numpy as np
import pytest

from pipevision.calib_files import load_system_extrinsics
from pipevision.calibration.board_images import SyntheticSetConfig
from pipevision.calibration.corners import Board
from pipevision.calibration.system_calib import SystemConfig
from pipevision.calibration.workflow import ArmInput, run_stereo, run_system
from pipevision.sim.render.calibration_set import (
    board_mount,
    render_calibration_set,
    write_calibration_set,
)
from pipevision.transforms import invert_T, rotation_angle

pytestmark = pytest.mark.slow
CFG = SyntheticSetConfig(n_views=12, seed=1)


@pytest.fixture(scope="module")
def rendered(tmp_path_factory):
    s = render_calibration_set(CFG)
    folder = write_calibration_set(s, tmp_path_factory.mktemp("rendered"))
    return s, folder


def test_the_set_is_what_it_claims(rendered):
    s, folder = rendered
    assert len(s.left) == len(s.right) == CFG.n_views == len(glob.glob(str(folder / "left_*.png")))
    np.testing.assert_allclose(s.T_link_board, board_mount(CFG))
    for T_cb, T_bl in zip(s.Ts_cam_board, s.Ts_base_link, strict=True):
        # the board truth of each render is the kinematic chain camera <- base <- wrist <- board
        np.testing.assert_allclose(T_cb, invert_T(s.T_base_cam) @ T_bl @ s.T_link_board, atol=1e-9)
    assert s.left[0].shape == (s.rig.left.height, s.rig.left.width, 3)


def test_stereo_and_system_truth_from_rendered_images(rendered, tmp_path):
    s, folder = rendered
    board = Board(CFG.cols, CFG.rows, CFG.square_m)
    cal, _ = run_stereo(
        str(folder / "left_*.png"), str(folder / "right_*.png"), board, tmp_path / "calib",
        progress=False,
    )  # fmt: skip
    assert len(cal.pairs) == CFG.n_views
    for est, true in ((cal.rig.left, s.rig.left), (cal.rig.right, s.rig.right)):
        np.testing.assert_allclose([est.fx, est.fy], [true.fx, true.fy], rtol=0.005)
        np.testing.assert_allclose([est.cx, est.cy], [true.cx, true.cy], atol=0.005 * true.width)
    dt = cal.rig.T_right_left[:3, 3] - s.rig.T_right_left[:3, 3]
    assert np.linalg.norm(dt) < 0.002
    dR = rotation_angle(cal.rig.T_right_left[:3, :3], s.rig.T_right_left[:3, :3])
    assert np.degrees(dR) < 0.1

    for method, W in (("chain", str(folder / "board_transform.txt")), ("park", None)):
        out = tmp_path / f"system_{method}"
        run_system(
            str(folder / "left_*.png"), ArmInput(joints=str(folder / "joints.csv")), board, out,
            SystemConfig(method=method), calib=str(tmp_path / "calib"), board_transform=W,
            progress=False,
        )  # fmt: skip
        ext = load_system_extrinsics(out / "system_extrinsics.yaml")
        for est, true in ((ext.T_base_cam, s.T_base_cam), (ext.T_vehicle_cam, s.T_vehicle_cam)):
            assert np.linalg.norm(est[:3, 3] - true[:3, 3]) < 0.002, method
            assert np.degrees(rotation_angle(est[:3, :3], true[:3, :3])) < 0.1, method
