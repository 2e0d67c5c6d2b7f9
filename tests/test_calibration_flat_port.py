"""Flat-port calibration from in-water board corners: ports, stereo pose, with and without air."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import REPO

from pipevision.calib_files.housing import load_housing
from pipevision.calibration.board_images import SyntheticSetConfig
from pipevision.calibration.corners import Board, Detection
from pipevision.calibration.flat_port import LENS_WARNING, calibrate_flat_ports
from pipevision.calibration.intrinsics import CalibConfig
from pipevision.calibration.port_views import port_board_views, port_corners
from pipevision.calibration.stereo_calib import stereo_calibrate
from pipevision.errors import CalibrationError

BOARD = Board(9, 6, 0.04)


@pytest.fixture(scope="module")
def truth():
    return load_housing(REPO / "calib" / "sim_port").scaled(0.25)  # 323x241


def _views(truth, noise_px, seed=0, n=8):
    cfg = SyntheticSetConfig(range_m=(0.7, 2.0), margin=0.02)
    rng = np.random.default_rng(seed)
    Ts = port_board_views(truth, cfg, n, rng)
    uv_l, uv_r = port_corners(truth, Ts, cfg)
    uv_l = uv_l + rng.normal(0, noise_px, uv_l.shape)
    uv_r = uv_r + rng.normal(0, noise_px, uv_r.shape)
    size = (truth.left.width, truth.left.height)

    def dets(uv):
        return [Detection(str(i), c.astype(np.float32), size, "ideal") for i, c in enumerate(uv)]

    pinhole, _, _, mono_l, _ = stereo_calibrate(dets(uv_l), dets(uv_r), BOARD, CalibConfig())
    return uv_l, uv_r, pinhole, mono_l.Ts_cam_board, Ts


def _port_errors(est, truth):
    out = []
    for e, t in ((est.left, truth.left), (est.right, truth.right)):
        angle = np.degrees(np.arccos(min(1.0, e.port.normal @ t.port.normal)))
        out.append((abs(e.port.d0_m - t.port.d0_m), angle))
    return out


def test_exact_corners_give_the_exact_ports(truth):
    uv_l, uv_r, pinhole, Ts0, Ts = _views(truth, 0.0)
    cal = calibrate_flat_ports(uv_l, uv_r, BOARD, Ts0, truth.T_right_left, truth.lens_rig(),
                               pinhole)  # fmt: skip
    assert cal.rms_px < 1e-4 and not cal.warnings and not cal.lens_estimated
    for d0_err, angle in _port_errors(cal.housing, truth):
        assert d0_err < 1e-6 and angle < 1e-4
    np.testing.assert_allclose(cal.housing.T_right_left, truth.T_right_left, atol=1e-7)
    np.testing.assert_allclose(cal.Ts_cam_board, Ts, atol=1e-6)
    # the pinhole start was biased: the board poses moved by mm to fit the refraction
    assert np.max(np.abs(Ts0[:, :3, 3] - Ts[:, :3, 3])) > 1e-3


def test_noisy_corners_within_the_predicted_spread(truth):
    uv_l, uv_r, pinhole, Ts0, _ = _views(truth, 0.05, seed=1)
    cal = calibrate_flat_ports(uv_l, uv_r, BOARD, Ts0, pinhole.T_right_left, truth.lens_rig(),
                               pinhole)  # fmt: skip
    assert 0.04 < cal.rms_px < 0.1
    for (d0_err, angle), s_d0, s_n in zip(
        _port_errors(cal.housing, truth), cal.d0_sigma_m, cal.normal_sigma_deg, strict=True
    ):
        assert d0_err < 4 * s_d0 and angle < 4 * s_n + 1e-3


def test_without_the_air_calibration_it_warns_and_still_fits(truth):
    uv_l, uv_r, pinhole, Ts0, _ = _views(truth, 0.0, seed=2)
    cal = calibrate_flat_ports(uv_l, uv_r, BOARD, Ts0, pinhole.T_right_left, None, pinhole)
    assert cal.lens_estimated and cal.warnings == (LENS_WARNING,)
    assert "correlated" in LENS_WARNING and cal.rms_px < 0.05
    fx_err = abs(cal.housing.left.lens.fx / truth.left.lens.fx - 1)
    assert fx_err < 0.02


def test_mismatched_inputs_are_refused(truth, sim_rig):
    uv_l, uv_r, pinhole, Ts0, _ = _views(truth, 0.0)
    with pytest.raises(CalibrationError, match="views with corners in both"):
        calibrate_flat_ports(uv_l[:5], uv_r, BOARD, Ts0, np.eye(4), truth.lens_rig(), pinhole)
    with pytest.raises(CalibrationError, match="same resolution"):
        calibrate_flat_ports(uv_l, uv_r, BOARD, Ts0, truth.T_right_left, sim_rig, pinhole)
