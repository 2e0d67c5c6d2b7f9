"""The synthetic renderer against analytic geometry, physics and its own promises."""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np
import pytest
from conftest import make_scene, ray_cylinder_mask

from pipevision.errors import ConfigError
from pipevision.sim.render.imaging import _read_out
from pipevision.sim.render.renderer import Renderer
from pipevision.sim.render.scene import Board, Floor, Pipe, Scene
from pipevision.sim.render.truth import LABEL_FLOOR, LABEL_PIPE
from pipevision.sim.render.water import WATERS, water_condition
from pipevision.transforms import invert_T, make_T, rot_x


def analytic_cylinder_mask(cam, T_world_cam, pipe: Pipe) -> np.ndarray:
    """(H, W) bool: pixel-centre rays that hit the closed cylinder, by ray-quadric algebra."""
    d = cam.pixel_rays().reshape(-1, 3).astype(float) @ T_world_cam[:3, :3].T
    o = np.broadcast_to(T_world_cam[:3, 3], d.shape)
    return ray_cylinder_mask(o, d, pipe, (cam.height, cam.width))


def iou(a: np.ndarray, b: np.ndarray) -> float:
    return float((a & b).sum() / max((a | b).sum(), 1))


@pytest.fixture(scope="module")
def full_clear(sim_rig, robot):
    return Renderer(sim_rig, "clear", robot=robot)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_pipe_mask_matches_analytic_silhouette_full_resolution(full_clear, robot, seed):
    scene = make_scene(robot, seed, arm=None)
    pair = full_clear.render(scene, seed)
    T_wl, T_wr = full_clear.camera_poses(scene.T_world_vehicle)
    for cam, T_wc, truth in (
        (pair.rig.left, T_wl, pair.truth.left),
        (pair.rig.right, T_wr, pair.truth.right),
    ):
        expected = analytic_cylinder_mask(cam, T_wc, scene.pipes[0])
        assert expected.sum() > 5000, "the pipe should be well in view"
        assert iou(truth.pipe_mask(0), expected) >= 0.97


def test_depth_truth_is_the_hit_z(full_clear, robot):
    scene = make_scene(robot, 4, arm=None)
    pair = full_clear.render(scene, 0)
    T_cam_world = invert_T(pair.truth.T_world_cam)
    floor = pair.truth.left.labels == LABEL_FLOOR
    v, u = np.nonzero(floor)
    i = np.random.default_rng(0).choice(len(u), 200, replace=False)
    rays = pair.rig.left.unproject(np.column_stack([u[i], v[i]]).astype(float))
    z = pair.truth.left.depth[v[i], u[i]]
    P_world = (
        invert_T(T_cam_world)[:3, :3] @ (rays * z[:, None]).T + pair.truth.T_world_cam[:3, 3:4]
    )
    np.testing.assert_allclose(P_world[2], scene.floor.depth_m, atol=1e-4)


def test_renders_are_deterministic_per_seed(small_rig, robot):
    r = Renderer(small_rig, "slightly_turbid", robot=robot)
    scene = make_scene(robot, 1, arm="reach")
    a, b, c = r.render(scene, 7), r.render(scene, 7), r.render(scene, 8)
    assert np.array_equal(a.left, b.left) and np.array_equal(a.right, b.right)
    assert not np.array_equal(a.left, c.left), "another seed must give other sensor noise"
    assert np.array_equal(a.truth.left.labels, c.truth.left.labels)


def test_noise_statistics_follow_shot_and_read_noise():
    lut = (np.arange(4096) // 16).astype(np.uint8)  # linear 8-bit read-out
    level, full_well, read = 0.5, 400.0, 0.01
    img = np.full((200, 300, 3), level, np.float32)
    gain = np.ones(img.shape[:2], np.float32)
    out = _read_out(img, gain, 12345, full_well, read, lut).astype(float) / 256.0
    sigma = np.sqrt(level / full_well + read**2)
    assert abs(out.mean() - level) < 0.003
    assert out.std() == pytest.approx(sigma, rel=0.05)
    assert not np.array_equal(out, _read_out(img, gain, 54321, full_well, read, lut) / 256.0)
    half = _read_out(img, gain * 0.5, 12345, full_well, read, lut).astype(float) / 256.0
    assert half.mean() == pytest.approx(level / 2, abs=0.003), "the gain scales the signal"


def test_water_attenuation_follows_image_formation_model(small_rig, robot):
    """A bare floor seen at two heights: per channel I = J e^(-beta r) + B (1 - e^(-beta r))."""
    cond = dataclasses.replace(
        water_condition("clear"), psf_sigma_px=0.0, vignetting=0.0, read_noise=0.0, full_well_e=1e9
    )
    cond = dataclasses.replace(cond, sun=0.0)
    floor = Floor(tile_m=100.0, grout_m=0.0)  # one uniform tile under the camera
    r = Renderer(small_rig, cond, robot=robot, supersample=False)
    means = []
    for depth in (3.0, 2.0):
        T = make_T(np.eye(3), (0, 0, depth))
        pair = r.render(Scene(floor=floor, T_world_vehicle=T, draw_vehicle=False), 0)
        lin = (pair.left[..., ::-1].astype(float) / 255.0) ** 2.2
        h, w = lin.shape[:2]
        centre = lin[h // 2 - 5 : h // 2 + 5, w // 2 - 5 : w // 2 + 5].reshape(-1, 3).mean(axis=0)
        z = pair.truth.left.depth[h // 2, w // 2] * np.linalg.norm(
            small_rig.left.unproject(np.array([[w // 2, h // 2]], float))
        )
        means.append((centre, z))
    (i1, r1), (i2, r2) = means
    beta, B = np.array(cond.beta_D), np.array(cond.B_inf)
    # Eliminate the unknown J (albedo x light): J = (I - B (1 - e^(-beta r))) e^(beta r).
    j1 = (i1 - B * (1 - np.exp(-beta * r1))) * np.exp(beta * r1)
    j2 = (i2 - B * (1 - np.exp(-beta * r2))) * np.exp(beta * r2)
    np.testing.assert_allclose(j1, j2, rtol=0.03)
    assert np.all(j1 > 0.05)
    assert abs(r1 - r2) > 0.5


def test_contrast_falls_with_turbidity(small_rig, robot):
    scene = make_scene(robot, 2, arm=None)
    contrast = {}
    for name in ("clear", "slightly_turbid", "very_turbid"):
        pair = Renderer(small_rig, name, robot=robot).render(scene, 0)
        bgr = pair.left.astype(float)
        pipe, floor = pair.truth.left.pipe_mask(0), pair.truth.left.labels == LABEL_FLOOR
        contrast[name] = np.linalg.norm(bgr[pipe].mean(axis=0) - bgr[floor].mean(axis=0))
    assert contrast["clear"] > contrast["slightly_turbid"] > contrast["very_turbid"] > 0


def test_night_is_lit_by_the_vehicle_lamps(small_rig, robot):
    scene = make_scene(robot, 3, arm=None)
    day = Renderer(small_rig, "clear", robot=robot).render(scene, 0).left.astype(float)
    night = Renderer(small_rig, "night", robot=robot).render(scene, 0).left.astype(float)
    h, w = night.shape[:2]
    # The lamps point down-forward: the image's far (top) corners fall off much more than by day.
    corner, centre = night[: h // 8, : w // 8].mean(), night[h // 3 : 2 * h // 3, w // 3 :].mean()
    day_ratio = day[: h // 8, : w // 8].mean() / day[h // 3 : 2 * h // 3, w // 3 :].mean()
    assert corner / centre < 0.8 * day_ratio


def test_pipe_casts_a_shadow_on_the_floor(small_rig, robot):
    scene = make_scene(robot, 5, arm=None)
    r = Renderer(
        small_rig, dataclasses.replace(water_condition("clear"), read_noise=0.0), robot=robot
    )
    with_pipe = r.render(scene, 0)
    without = r.render(dataclasses.replace(scene, pipes=()), 0)
    floor = with_pipe.truth.left.labels == LABEL_FLOOR
    darker = floor & (without.left.astype(int).sum(-1) - with_pipe.left.astype(int).sum(-1) > 30)
    assert darker.sum() > 50, "the sun's shadow of the pipe must darken the floor"
    # The shadow lies beside the pipe, not far away: within a few pipe widths of its mask.
    near = cv2.dilate(with_pipe.truth.left.pipe_mask(0).astype(np.uint8), np.ones((25, 25))) > 0
    assert (darker & near).sum() > 0.9 * darker.sum()


def test_arm_in_view_occludes_and_has_its_own_mask(small_rig, robot):
    scene = make_scene(robot, 0, arm="reach", under_gripper=True)
    pair = Renderer(small_rig, "clear", robot=robot).render(scene, 0)
    arm, pipe = pair.truth.left.arm_mask, pair.truth.left.pipe_mask(0)
    assert arm.sum() > 500
    assert not (arm & pipe).any()
    no_arm = Renderer(small_rig, "clear", robot=robot).render(
        dataclasses.replace(scene, q_arm=None), 0
    )
    assert no_arm.truth.left.pipe_mask(0).sum() > pipe.sum(), "the arm hides part of the pipe"


def test_binning_halves_the_image_and_matches_the_full_resolution_render(sim_rig, robot):
    scene = make_scene(robot, 0, arm=None)
    full = Renderer(sim_rig, "clear", robot=robot).render(scene, 0)
    binned = Renderer(sim_rig, "clear", robot=robot, binning=2).render(scene, 0)
    assert binned.left.shape == (482, 646, 3) and binned.truth.left.labels.shape == (482, 646)
    assert binned.rig.left.fx == pytest.approx(sim_rig.left.fx / 2)
    # The same scene: the pipe covers a quarter of the pixels, with the same colour.
    assert binned.truth.left.pipe_mask(0).sum() == pytest.approx(
        full.truth.left.pipe_mask(0).sum() / 4, rel=0.02
    )
    down = cv2.resize(full.left, (646, 482), interpolation=cv2.INTER_AREA).astype(float)
    pipe = binned.truth.left.pipe_mask(0)
    np.testing.assert_allclose(binned.left[pipe].mean(axis=0), down[pipe].mean(axis=0), atol=4.0)


def test_checkerboard_corners_are_where_the_camera_model_projects_them(sim_rig, robot):
    """Geometry, distortion and texture filtering together: OpenCV finds the corners to 0.1 px."""
    board = Board(cols=8, rows=6, square_m=0.05, link=None)
    T_world_vehicle = np.eye(4)
    T_world_cam = T_world_vehicle @ robot.T_vehicle_cam
    T_cam_board = make_T(rot_x(0.25), (-0.17, -0.12, 1.1))
    board = dataclasses.replace(board, T_link_board=T_world_cam @ T_cam_board)
    scene = Scene(boards=(board,), T_world_vehicle=T_world_vehicle, draw_vehicle=False)
    pair = Renderer(sim_rig, "clear", robot=robot).render(scene, 0)
    grey = cv2.cvtColor(pair.left, cv2.COLOR_BGR2GRAY)
    found, corners = cv2.findChessboardCorners(grey, (8, 6))
    assert found
    corners = cv2.cornerSubPix(
        grey, corners, (7, 7), (-1, -1), (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 50, 1e-4)
    ).reshape(-1, 2)
    P_cam = board.object_points() @ T_cam_board[:3, :3].T + T_cam_board[:3, 3]
    expected = pair.rig.left.project(P_cam)
    if np.linalg.norm(corners[0] - expected[0]) > np.linalg.norm(corners[0] - expected[-1]):
        corners = corners[::-1]  # OpenCV may start from the other end
    err = np.linalg.norm(corners - expected, axis=1)
    assert np.median(err) < 0.1 and err.max() < 0.3


def test_every_condition_renders_and_unknown_names_are_refused(small_rig, robot):
    scene = make_scene(robot, 0, arm=None)
    for name in WATERS:
        pair = Renderer(small_rig, name, robot=robot).render(scene, 0)
        assert pair.left.dtype == np.uint8 and pair.left.shape == (241, 323, 3)
        assert (pair.truth.left.labels == LABEL_PIPE).sum() > 100
    with pytest.raises(ConfigError, match="unknown water condition 'murky'; expected one of"):
        Renderer(small_rig, "murky", robot=robot)


def test_binned_render_is_as_sharp_as_the_full_resolution_one_binned(sim_rig, robot):
    """Blur sigmas are per full-resolution pixel: binning must halve them, not keep them.

    The Laplacian's variance is very sensitive to the blur: keeping the full-resolution sigmas
    gives 0.2 here, halving them about 1.7 (the binned render samples one ray per binned pixel,
    slightly sharper than the 2x2 area average of the full-resolution image).
    """
    cond = dataclasses.replace(water_condition("slightly_turbid"), read_noise=0.0, full_well_e=1e9)
    scene = make_scene(robot, 6, arm=None)
    full = Renderer(sim_rig, cond, robot=robot).render(scene, 0).left
    binned = Renderer(sim_rig, cond, robot=robot, binning=2).render(scene, 0).left
    down = cv2.resize(full, (646, 482), interpolation=cv2.INTER_AREA)

    def sharpness(img: np.ndarray) -> float:
        grey = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY).astype(float)
        return float(cv2.Laplacian(grey, cv2.CV_64F)[20:-20, 20:-20].var())

    ratio = sharpness(binned) / sharpness(down)
    assert 0.6 < ratio < 2.0, f"binned / downsampled sharpness {ratio:.2f}"
