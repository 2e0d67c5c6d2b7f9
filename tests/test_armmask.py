"""Arm mask reprojection against the renderer's arm labels, and its geometry helpers."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from conftest import make_scene

from pipevision.errors import ConfigError
from pipevision.projection import clip_near, clip_polygon_to_box
from pipevision.sim.render import Renderer
from pipevision.sim.scenario import ARM_POSTURES
from pipevision.vision.image.armmask import ArmMaskConfig, ArmMasker, shape_vertices


def test_cylinder_polyhedron_contains_the_cylinder():
    rng = np.random.default_rng(0)
    V = shape_vertices("cylinder", (0.05, 0.2), 0.0, 8)
    a = rng.uniform(0, 2 * np.pi, 500)
    P = np.column_stack([0.05 * np.cos(a), 0.05 * np.sin(a), rng.uniform(-0.1, 0.1, 500)])
    # inside the convex hull in the xy plane: the 8-gon circumscribes the circle
    hull = cv2.convexHull(V[:, :2].astype(np.float32))
    inside = [cv2.pointPolygonTest(hull, (float(x), float(y)), True) >= -1e-6 for x, y, _ in P]
    assert all(inside)
    assert np.abs(V[:, 2]).max() == pytest.approx(0.1)


def test_box_and_sphere_vertices_with_margin():
    V = shape_vertices("box", (0.2, 0.1, 0.4), 0.01, 16)
    np.testing.assert_allclose(V.max(axis=0), [0.11, 0.06, 0.21])
    S = shape_vertices("sphere", (0.1,), 0.0, 16)
    assert np.linalg.norm(S, axis=1).min() > 0.1
    with pytest.raises(ConfigError, match="unknown shape kind"):
        shape_vertices("mesh", (1.0,), 0.0, 16)


def test_clip_near_keeps_the_front_part_of_a_solid():
    V = shape_vertices("box", (1.0, 1.0, 1.0), 0.0, 16)  # z in [-0.5, 0.5]
    C = clip_near(V, 0.1)
    assert C[:, 2].min() == pytest.approx(0.1)
    assert len(clip_near(V - [0, 0, 2.0], 0.1)) == 0
    np.testing.assert_array_equal(clip_near(V + [0, 0, 2.0], 0.1), V + [0, 0, 2.0])


def test_clip_polygon_to_box():
    square = np.array([[-2.0, -2.0], [2.0, -2.0], [2.0, 2.0], [-2.0, 2.0]])
    out = clip_polygon_to_box(square, (-1.0, -1.0, 1.0, 1.0))
    assert cv2.contourArea(out.astype(np.float32)) == pytest.approx(4.0)
    inner = square * 0.25
    np.testing.assert_array_equal(clip_polygon_to_box(inner, (-1, -1, 1, 1)), inner)


@pytest.fixture(scope="module")
def arm_render(small_rig, robot):
    scene = make_scene(robot, 1, arm="reach", under_gripper=True)
    return scene, Renderer(small_rig, "clear", robot=robot).render(scene, 1)


@pytest.mark.parametrize("side", ["left", "right"])
def test_mask_covers_the_rendered_arm(arm_render, robot, side):
    scene, pair = arm_render
    cam = pair.rig.left if side == "left" else pair.rig.right
    T = None if side == "left" else pair.rig.T_left_right
    truth = (pair.truth.left if side == "left" else pair.truth.right).arm_mask
    assert truth.sum() > 500  # the arm is in view
    masker = ArmMasker(robot)
    mask = masker.mask(scene.q_arm, cam, T, scene.q_fingers, scale=0.25)
    assert (mask & truth).sum() / truth.sum() > 0.995
    assert mask.sum() < 1.8 * truth.sum()  # a margin, not the whole image
    # without margins the mask hugs the arm: nearly all of it within 2 px of an arm pixel
    tight = ArmMasker(robot, ArmMaskConfig(margin_m=0.0, margin_px=0.0))
    m0 = tight.mask(scene.q_arm, cam, T, scene.q_fingers, scale=0.25)
    near = cv2.dilate(truth.astype(np.uint8), np.ones((5, 5), np.uint8)) > 0
    assert (m0 & near).sum() / m0.sum() > 0.9


def test_stowed_arm_is_out_of_view(small_rig, robot):
    m = ArmMasker(robot).mask(np.array(ARM_POSTURES["stowed"]), small_rig.left, scale=0.25)
    assert m.sum() < 0.01 * m.size


def test_extrinsics_move_the_mask(small_rig, robot):
    q = np.array(ARM_POSTURES["reach"])
    m0 = ArmMasker(robot).mask(q, small_rig.left, scale=0.25)
    T = robot.T_base_cam.copy()
    T[:3, 3] += T[:3, :3] @ np.array([0.05, 0.0, 0.0])  # camera 5 cm to its right
    m1 = ArmMasker(robot, T_base_cam=T).mask(q, small_rig.left, scale=0.25)
    cu0 = np.nonzero(m0)[1].mean()
    cu1 = np.nonzero(m1)[1].mean()
    assert cu1 < cu0 - 2.0  # the arm moves left in the image


def test_config_errors():
    with pytest.raises(ConfigError, match="margins"):
        ArmMaskConfig(margin_m=-0.01)
