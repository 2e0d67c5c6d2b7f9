"""The renderer behind flat ports (calib/sim_port) against the refractive model's geometry."""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np
import pytest
from conftest import REPO, make_scene, ray_cylinder_mask

from pipevision.calib_files.housing import load_housing
from pipevision.sim.render.renderer import Renderer
from pipevision.sim.render.scene import Board, Scene
from pipevision.transforms import make_T, rot_x


@pytest.fixture(scope="module")
def housing():
    return load_housing(REPO / "calib" / "sim_port").scaled(0.5)  # 646x482


@pytest.fixture(scope="module")
def renderer(housing, robot):
    return Renderer(housing.lens_rig(), "clear", robot=robot, housing=housing)


@pytest.fixture(scope="module")
def small_housing(housing):
    return housing.scaled(0.5)  # 323x241


@pytest.fixture(scope="module")
def small_renderer(small_housing, robot):
    return Renderer(small_housing.lens_rig(), "clear", robot=robot, housing=small_housing)


def iou(a: np.ndarray, b: np.ndarray) -> float:
    return float((a & b).sum() / max((a | b).sum(), 1))


def test_housing_must_match_the_rig(housing, robot, sim_rig):
    with pytest.raises(ValueError, match="housing.lens_rig"):
        Renderer(sim_rig.scaled(0.5), robot=robot, housing=housing)


@pytest.mark.parametrize("seed", [0, 3])
def test_pipe_silhouette_is_the_refractive_models(small_renderer, small_housing, robot, seed):
    housing = small_housing
    scene = make_scene(robot, seed, arm=None)
    pair = small_renderer.render(scene, seed)
    T_wl, T_wr = small_renderer.camera_poses(scene.T_world_vehicle)
    for cam, T_wc, truth in (
        (housing.left, T_wl, pair.truth.left),
        (housing.right, T_wr, pair.truth.right),
    ):
        o_cam, d_cam = cam.pixel_rays()
        R, t = T_wc[:3, :3], T_wc[:3, 3]
        shape = (cam.height, cam.width)
        expected = ray_cylinder_mask(o_cam @ R.T + t, d_cam @ R.T, scene.pipes[0], shape)
        assert expected.sum() > 300, "the pipe should be well in view"
        mask = truth.pipe_mask(0)
        assert iou(mask, expected) >= 0.97
        # the same water directions from the projection centre (no port offset) miss by more,
        # and the lens' own rays in air (no refraction) by far more
        central = ray_cylinder_mask(np.tile(t, (len(d_cam), 1)), d_cam @ R.T, scene.pipes[0], shape)
        air = cam.lens.pixel_rays().reshape(-1, 3).astype(float)
        in_air = ray_cylinder_mask(np.tile(t, (len(air), 1)), air @ R.T, scene.pipes[0], shape)
        assert (mask ^ expected).sum() < (mask ^ central).sum()
        assert iou(mask, in_air) < 0.6
        # depth truth is the z of the hit in the camera frame: the floor plane's z there
        z = truth.depth[mask]
        assert np.all(np.isfinite(z)) and 0.5 < np.median(z) < 4.0


def test_checkerboard_corners_are_where_the_port_model_projects_them(renderer, housing, robot):
    """OpenCV finds the corners of a board rendered through the ports within 0.1 px."""
    board = Board(cols=8, rows=6, square_m=0.05, link=None)
    T_world_vehicle = np.eye(4)
    T_world_cam = T_world_vehicle @ robot.T_vehicle_cam
    T_cam_board = make_T(rot_x(0.25), (-0.17, -0.12, 1.1))
    board = dataclasses.replace(board, T_link_board=T_world_cam @ T_cam_board)
    scene = Scene(boards=(board,), T_world_vehicle=T_world_vehicle, draw_vehicle=False)
    pair = renderer.render(scene, 0)
    grey = cv2.cvtColor(pair.left, cv2.COLOR_BGR2GRAY)
    found, corners = cv2.findChessboardCorners(grey, (8, 6))
    assert found
    crit = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 50, 1e-4)
    corners = cv2.cornerSubPix(grey, corners, (5, 5), (-1, -1), crit).reshape(-1, 2)
    P_cam = board.object_points() @ T_cam_board[:3, :3].T + T_cam_board[:3, 3]
    expected = housing.left.project(P_cam)
    if np.linalg.norm(corners[0] - expected[0]) > np.linalg.norm(corners[0] - expected[-1]):
        corners = corners[::-1]
    err = np.linalg.norm(corners - expected, axis=1)
    assert np.median(err) < 0.1 and err.max() < 0.3
    pinhole = pair.rig.left.project(P_cam)  # the lens alone, as if in air: far off
    assert np.median(np.linalg.norm(corners - pinhole, axis=1)) > 10
