"""Rendered scenes through ports the calibration does not assume, ends in and out of view.

The true rig is calib/sim_port (half resolution) with 15 mm of glass of index 1.52 in water of
1.333: not the 10 mm, 1.49 and 1.335 the flat-port fit and calib/sim_port assume. The ports are
calibrated from exact in-water corners (0.02 px noise) with the default glass and the water
index estimated (`PortConfig(n_water=None)`); the in-water pinhole approximation is fitted to
the same kind of views. Each detection is checked against the renderer's truth.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from conftest import REPO, make_scene

from pipevision.calib_files.housing import load_housing
from pipevision.calibration.board_images import SyntheticSetConfig
from pipevision.calibration.corners import Board
from pipevision.calibration.flat_port import PortConfig, calibrate_flat_ports
from pipevision.calibration.port_views import (
    pinhole_approximation,
    port_board_views,
    port_corners,
)
from pipevision.housing import RefractiveCamera, RefractiveRig
from pipevision.sim.render.renderer import Renderer
from pipevision.vision.frame import StereoFrame
from pipevision.vision.pipeline import Pipeline

FOREIGN = {"thickness_m": 0.015, "n_glass": 1.52, "n_water": 1.333}


@pytest.fixture(scope="module")
def foreign_runs(robot):
    base = load_housing(REPO / "calib" / "sim_port").scaled(0.5)
    cams = [
        RefractiveCamera(c.lens, dataclasses.replace(c.port, **FOREIGN))
        for c in (base.left, base.right)
    ]
    truth = RefractiveRig(cams[0], cams[1], base.T_right_left)
    sc = SyntheticSetConfig(range_m=(0.7, 2.0), margin=0.02)
    rng = np.random.default_rng(11)
    Ts = port_board_views(truth, sc, 12, rng)
    uv_l, uv_r = port_corners(truth, Ts, sc)
    uv_l += rng.normal(0, 0.02, uv_l.shape)
    uv_r += rng.normal(0, 0.02, uv_r.shape)
    lens = truth.lens_rig()
    board = Board(sc.cols, sc.rows, sc.square_m)
    cfg = PortConfig(n_water=None)
    cal = calibrate_flat_ports(uv_l, uv_r, board, Ts, truth.T_right_left, lens, lens, cfg)
    approx = pinhole_approximation(truth, n_views=12)
    renderer = Renderer(lens, "clear", robot=robot, housing=truth)
    flat = Pipeline(approx, robot=robot, housing=cal.housing)
    out = []
    for seed, ends_in_view in ((2, True), (4, False), (7, False)):
        scene = make_scene(robot, seed, arm="stowed", range_m=(0.8, 1.6), ends_in_view=ends_in_view)
        pair = renderer.render(scene, seed)
        frame = StereoFrame(
            pair.left, pair.right, seed, q_arm=scene.q_arm, gravity_cam=pair.truth.gravity_cam
        )
        out.append((ends_in_view, pair.truth.pipes[0], flat.process(frame)))
    return cal, out


@pytest.mark.slow
def test_foreign_ports_calibrate_to_the_water_index(foreign_runs):
    cal, _ = foreign_runs
    assert abs(cal.housing.left.port.n_water - FOREIGN["n_water"]) < 5e-4
    assert cal.housing.left.port.thickness_m == 0.01  # assumed, and absorbed by d0


@pytest.mark.slow
def test_foreign_ports_pose_within_1cm_1deg_ends_in_and_out(foreign_runs):
    _, runs = foreign_runs
    for ends_in_view, truth, det in runs:
        assert det.detected and det.axis.method.startswith("rays")
        u, p = det.axis.direction, det.axis.point
        w = truth.axis_point - p
        assert np.linalg.norm(w - (w @ u) * u) < 0.01
        assert np.degrees(np.arccos(min(1.0, abs(u @ truth.axis_dir)))) < 1.0
        if ends_in_view:
            assert det.end is not None
            assert min(np.linalg.norm(det.end.point - e) for e in truth.end_points) < 0.01
