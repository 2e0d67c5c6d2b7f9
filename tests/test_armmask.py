"""Arm mask reprojection against the renderer's arm labels, and its geometry helpers."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from conftest import make_scene

from pipevision.errors import ConfigError
from pipevision.projection import clip_near, clip_polygon_to_box
from pipevision.sim.render.renderer import Renderer
from pipevision.sim.render.scenario import ARM_POSTURES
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


def _pixel_rays(cam) -> np.ndarray:
    """(H*W, 3) rays (x, y, 1) of every pixel centre, undistorted by OpenCV (not pipevision)."""
    v, u = np.mgrid[0 : cam.height, 0 : cam.width]
    px = np.column_stack([u.ravel(), v.ravel()]).astype(np.float64).reshape(-1, 1, 2)
    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-12)
    xy = cv2.undistortPoints(px, cam.K, cam.D, None, None, None, crit).reshape(-1, 2)
    return np.column_stack([xy, np.ones(len(xy))])


def _slab(o: float, d: np.ndarray, half: float) -> tuple[np.ndarray, np.ndarray]:
    """Ray parameters where |o + t d| <= half along one axis (per ray; d may be 0)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        t0, t1 = (-half - o) / d, (half - o) / d
    lo, hi = np.minimum(t0, t1), np.maximum(t0, t1)
    flat = d == 0
    lo[flat], hi[flat] = (-np.inf, np.inf) if abs(o) <= half else (np.inf, -np.inf)
    return lo, hi


def _quadric(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Ray parameters where a t^2 + b t + c <= 0 (a >= 0), as an interval per ray."""
    disc = b * b - 4 * a * c
    root = np.sqrt(np.maximum(disc, 0.0))
    with np.errstate(divide="ignore", invalid="ignore"):
        lo, hi = (-b - root) / (2 * a), (-b + root) / (2 * a)
    miss = disc < 0
    lo[miss], hi[miss] = np.inf, -np.inf
    para = a == 0  # parallel to a cylinder's axis: inside or not, all along
    lo[para] = np.where(c[para] <= 0, -np.inf, np.inf)
    hi[para] = np.where(c[para] <= 0, np.inf, -np.inf)
    return lo, hi


def raycast_silhouette(shapes, T_vehicle_cam, cam, grow_m: float = 0.0) -> np.ndarray:
    """(H, W) bool: pixels whose ray hits any of `shapes` [(shape, T_vehicle_shape)] in front.

    A plain per-pixel ray-vs-primitive test (box slabs, cylinder quadric and caps, sphere),
    written here as the independent reference of the arm mask (no projection.py, no hulls).
    """
    rays = _pixel_rays(cam)
    hit = np.zeros(len(rays), bool)
    for shape, T_vehicle_shape in shapes:
        T = np.linalg.inv(T_vehicle_shape) @ T_vehicle_cam  # camera in the shape frame
        o, d = T[:3, 3], rays @ T[:3, :3].T
        size = np.asarray(shape.size, float) + (2 * grow_m if shape.kind == "box" else grow_m)
        if shape.kind == "box":
            ivs = [_slab(o[i], d[:, i], size[i] / 2) for i in range(3)]
        elif shape.kind == "cylinder":
            a = d[:, 0] ** 2 + d[:, 1] ** 2
            b = 2 * (o[0] * d[:, 0] + o[1] * d[:, 1])
            c = np.full(len(d), o[0] ** 2 + o[1] ** 2 - size[0] ** 2)
            half = np.asarray(shape.size, float)[1] / 2 + grow_m
            ivs = [_quadric(a, b, c), _slab(o[2], d[:, 2], half)]
        else:  # sphere
            a = np.einsum("ij,ij->i", d, d)
            ivs = [_quadric(a, 2 * d @ o, np.full(len(d), o @ o - size[0] ** 2))]
        lo = np.max([iv[0] for iv in ivs], axis=0)
        hi = np.min([iv[1] for iv in ivs], axis=0)
        hit |= (lo <= hi) & (hi > 0)
    return hit.reshape(cam.height, cam.width)


@pytest.fixture(scope="module")
def arm_render(small_rig, robot):
    scene = make_scene(robot, 1, arm="reach", under_gripper=True)
    return scene, Renderer(small_rig, "clear", robot=robot).render(scene, 1)


def _arm_shapes(poses):
    return [(s, T) for s, T in poses if not s.link.startswith("vehicle")]


@pytest.mark.parametrize("side", ["left", "right"])
def test_mask_covers_a_plain_ray_cast_of_the_arm(arm_render, robot, side):
    scene, pair = arm_render
    cam = pair.rig.left if side == "left" else pair.rig.right
    T = None if side == "left" else pair.rig.T_left_right
    T_vehicle_cam = robot.T_vehicle_cam if T is None else robot.T_vehicle_cam @ T
    seen = raycast_silhouette(
        _arm_shapes(robot.visual_poses(scene.q_arm, scene.q_fingers)), T_vehicle_cam, cam
    )
    assert seen.sum() > 500  # the arm is in view
    mask = ArmMasker(robot).mask(scene.q_arm, cam, T, scene.q_fingers, scale=0.25)
    assert (mask & seen).sum() / seen.sum() > 0.995
    assert mask.sum() < 1.8 * seen.sum()  # a margin, not the whole image
    # without margins the mask is the collision solids' silhouette: compare with their ray cast
    solids = raycast_silhouette(
        _arm_shapes(robot.shape_poses(scene.q_arm, scene.q_fingers)), T_vehicle_cam, cam
    )
    tight = ArmMasker(robot, ArmMaskConfig(margin_m=0.0, margin_px=0.0))
    m0 = tight.mask(scene.q_arm, cam, T, scene.q_fingers, scale=0.25)
    iou = (m0 & solids).sum() / (m0 | solids).sum()
    assert iou > 0.95, iou  # 0.975 (left), 0.978 (right) when written
    near = cv2.dilate(solids.astype(np.uint8), np.ones((5, 5), np.uint8)) > 0
    assert (m0 & ~near).sum() == 0 and (solids & ~m0).sum() / solids.sum() < 0.01
    # and the renderer's arm labels lie within the ray-cast silhouette of what it draws
    labels = (pair.truth.left if side == "left" else pair.truth.right).arm_mask
    grown = cv2.dilate(seen.astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
    assert (labels & ~grown).sum() <= 0.002 * labels.sum()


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
