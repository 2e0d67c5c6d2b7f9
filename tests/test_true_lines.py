"""True limb and terminal lines of a cylinder: tangency, signs, and the rendered silhouette."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from conftest import make_scene

from pipevision.camera import back_project_line, line_distance
from pipevision.sim.render.renderer import Renderer
from pipevision.transforms import invert_T
from pipevision.vision.edges.types import (
    angle_between_lines_deg,
    split_upper_lower,
    terminal_point,
)
from pipevision.vision.pose.true_lines import (
    axis_in_camera,
    limb_planes,
    line_errors,
    true_axis_line,
    true_limb_lines,
    true_terminal_line,
)

K = np.array([[1150.0, 0.0, 648.0], [0.0, 1149.0, 479.0], [0.0, 0.0, 1.0]])


def _random_cylinders(n=15, seed=0):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        p = np.array([*rng.uniform(-0.4, 0.4, 2), rng.uniform(0.8, 3.0)])
        d = rng.normal(size=3)
        d /= np.linalg.norm(d)
        yield p, d, float(rng.uniform(0.02, 0.08))


def test_limb_planes_are_tangent_and_contain_the_axis():
    for p, d, r in _random_cylinders():
        n = limb_planes(p, d, r)
        np.testing.assert_allclose(n @ d, 0.0, atol=1e-12)
        np.testing.assert_allclose(n @ p, r, atol=1e-12)
        np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0)


def test_limb_lines_back_project_to_the_tangent_planes():
    P = K @ np.hstack([np.eye(3), np.zeros((3, 1))])
    for p, d, r in _random_cylinders():
        lines = true_limb_lines(K, p, d, r)
        planes = np.array([back_project_line(ln, P) for ln in lines])
        n = limb_planes(p, d, r)
        # each line's plane is one of the two tangent planes, with the same sign
        for pl in planes:
            assert min(np.linalg.norm(pl[:3] - ni) for ni in n) < 1e-9
            assert abs(pl[3]) < 1e-12
        np.testing.assert_allclose(np.hypot(lines[:, 0], lines[:, 1]), 1.0)
        x = K @ p
        assert np.all(line_distance(lines[0], x[:2] / x[2]) > 0)  # the axis is inside
        assert np.all(line_distance(lines[1], x[:2] / x[2]) > 0)


def test_split_upper_lower_orders_by_row_for_a_horizontal_pipe():
    top = np.array([0.0, 1.0, -100.0])  # v = 100, pipe below (v > 100): positive side
    bottom = np.array([0.0, -1.0, 140.0])  # v = 140, pipe above
    up, lo = split_upper_lower(bottom, top)
    np.testing.assert_array_equal(up, top)
    np.testing.assert_array_equal(lo, bottom)


def test_camera_inside_the_cylinder_raises():
    with pytest.raises(ValueError, match="inside the cylinder"):
        limb_planes([0.0, 0.01, 1.0], [0.0, 0.0, 1.0], 0.05)


def test_line_errors_separate_angle_and_offset():
    true = np.array([0.0, 1.0, -100.0])
    shifted = np.array([0.0, 1.0, -102.0])
    ang, dist = line_errors(shifted, [[0.0, 102.0], [200.0, 102.0]], true)
    assert ang == pytest.approx(0.0, abs=1e-9) and dist == pytest.approx(2.0)
    rot = np.array([-np.sin(0.01), np.cos(0.01), 0.0])
    rot[2] = -rot[:2] @ [100.0, 100.0]
    ang, dist = line_errors(rot, [[0.0, 99.0], [200.0, 101.0]], true)
    assert ang == pytest.approx(np.degrees(0.01)) and dist == pytest.approx(0.0, abs=1e-6)
    assert angle_between_lines_deg(true, -true) == pytest.approx(0.0)


@pytest.fixture(scope="module")
def small_render(small_rig, robot):
    scene = make_scene(robot, 3, arm=None)
    return Renderer(small_rig, "clear", robot=robot).render(scene, 3)


def _mask_points(cam, mask):
    """Undistorted K-frame pixels of the mask's boundary pixel centres."""
    cs, _ = cv2.findContours(mask.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    uv = np.vstack([c.reshape(-1, 2) for c in cs]).astype(float)
    xy = cam.normalize(uv)
    return xy @ cam.K[:2, :2].T + cam.K[:2, 2]


@pytest.mark.parametrize("side", ["left", "right"])
def test_true_lines_bound_the_rendered_silhouette(small_render, side):
    pair = small_render
    cam = pair.rig.left if side == "left" else pair.rig.right
    T_cam_camx = np.eye(4) if side == "left" else pair.truth.T_cam_right
    ct = pair.truth.left if side == "left" else pair.truth.right
    pt = pair.truth.pipes[0]
    T = invert_T(T_cam_camx)
    ap, ad = axis_in_camera(T, pt.axis_point, pt.axis_dir)
    x = _mask_points(cam, ct.pipe_mask(0))
    limbs = true_limb_lines(cam.K, ap, ad, pt.radius)
    d = np.array([line_distance(ln, x) for ln in limbs])
    # every silhouette pixel centre is inside both limbs (up to the pixel-centre offset) ...
    assert d.min() > -0.75
    # ... and most boundary pixels lie within a pixel of one of them
    assert np.mean(np.abs(d).min(axis=0) < 1.0) > 0.8
    axis = true_axis_line(cam.K, ap, ad)
    for i, e in enumerate(pt.end_points):
        e_c = T[:3, :3] @ e + T[:3, 3]
        term = true_terminal_line(cam.K, e_c, ad if i else -ad, pt.radius)
        dt = line_distance(term, x)
        assert dt.min() > -0.75  # the whole silhouette is on the pipe's side
        assert dt.min() < 1.0  # and touches the terminal line
        # the terminal point lies on the axis image, beyond the projected end centre
        tp = terminal_point(term, axis)
        assert abs(line_distance(axis, tp)[0]) < 1e-6
