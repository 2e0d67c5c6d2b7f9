"""StereoRig and Rectification: rows align, maps sample the projection, triangulation."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from pipevision.camera import DISTORTION_MODELS, CameraModel
from pipevision.errors import CalibrationError
from pipevision.stereo import Rectification, StereoRig, triangulate
from pipevision.transforms import invert_T, make_T, transform_points

D_LEFT = {
    "plumb_bob": [-0.085, 0.062, 0.0004, -0.0003, 0.0],
    "rational_polynomial": [-0.2, 0.08, 0.0004, -0.0003, -0.01, 0.04, 0.01, 0.001],
    "equidistant": [-0.03, 0.01, -0.004, 0.001],
}
D_RIGHT = {
    "plumb_bob": [-0.079, 0.055, -0.0002, 0.0005, 0.0],
    "rational_polynomial": [-0.18, 0.07, -0.0002, 0.0005, -0.008, 0.03, 0.008, 0.001],
    "equidistant": [-0.025, 0.008, -0.003, 0.0008],
}


def make_rig(model: str = "plumb_bob", factor: float = 1.0) -> StereoRig:
    K_l = np.array([[1150.0, 0.0, 648.4], [0.0, 1149.2, 479.1], [0.0, 0.0, 1.0]])
    K_r = np.array([[1152.3, 0.0, 641.7], [0.0, 1151.6, 484.6], [0.0, 0.0, 1.0]])
    left = CameraModel(1292, 964, K_l, np.array(D_LEFT[model]), model, "left")
    right = CameraModel(1292, 964, K_r, np.array(D_RIGHT[model]), model, "right")
    R = Rotation.from_rotvec([0.004, -0.006, 0.002]).as_matrix()
    rig = StereoRig(left, right, make_T(R, -R @ np.array([0.28, 0.002, -0.0015])))
    return rig.scaled(factor) if factor != 1.0 else rig


def points_seen_by_both(rig: StereoRig, n: int = 300, seed: int = 0) -> np.ndarray:
    """(N, 3) seeded points in the left camera frame [m], 0.8-5 m away, inside both images."""
    rng = np.random.default_rng(seed)
    w, h = rig.left.size
    uv = np.column_stack([rng.uniform(0, w - 1, 4 * n), rng.uniform(0, h - 1, 4 * n)])
    P = rig.left.unproject(uv) * rng.uniform(0.8, 5.0, (4 * n, 1))
    uv_r = rig.right.project(transform_points(rig.T_right_left, P))
    inside = (uv_r[:, 0] > 0) & (uv_r[:, 0] < w - 1) & (uv_r[:, 1] > 0) & (uv_r[:, 1] < h - 1)
    return P[inside][:n]


def test_rig_properties() -> None:
    rig = make_rig()
    assert rig.baseline == pytest.approx(np.linalg.norm([0.28, 0.002, -0.0015]), abs=1e-12)
    assert np.allclose(rig.T_left_right @ rig.T_right_left, np.eye(4), atol=1e-15)
    # the right camera centre sits +0.28 m along the left camera's x axis
    assert rig.T_left_right[0, 3] == pytest.approx(0.28)


@pytest.mark.parametrize("model", DISTORTION_MODELS)
def test_rectified_rows_align_and_triangulation_recovers_points(model: str) -> None:
    rig = make_rig(model)
    rect = rig.rectify(0.0)
    P_cam = points_seen_by_both(rig)
    uv_l = rect.rectify_points(rig.left.project(P_cam), "left")
    uv_r = rect.rectify_points(
        rig.right.project(transform_points(rig.T_right_left, P_cam)), "right"
    )
    assert np.abs(uv_l[:, 1] - uv_r[:, 1]).max() < 1e-6
    # rectify_points agrees with P1, P2 applied to the point in the rect frame
    P_rect = transform_points(rect.T_rect_cam, P_cam)
    for P, uv in ((rect.P1, uv_l), (rect.P2, uv_r)):
        x = np.column_stack([P_rect, np.ones(len(P_rect))]) @ P.T
        assert np.abs(x[:, :2] / x[:, 2:] - uv).max() < 1e-6
    assert rect.baseline == pytest.approx(rig.baseline, rel=1e-9)
    assert rect.P2[0, 3] == pytest.approx(-rect.P2[0, 0] * rig.baseline, rel=1e-9)
    P_back = transform_points(rect.T_cam_rect, triangulate(rect, uv_l, uv_r))
    assert np.abs(P_back - P_cam).max() < 1e-8
    # Q maps (u, v, disparity, 1) to the same points (cv2.reprojectImageTo3D's contract)
    X = np.column_stack([uv_l, uv_l[:, 0] - uv_r[:, 0], np.ones(len(uv_l))]) @ rect.Q.T
    assert np.abs(X[:, :3] / X[:, 3:] - P_rect).max() < 1e-8


@pytest.mark.parametrize("model", DISTORTION_MODELS)
def test_maps_sample_the_raw_projection(model: str) -> None:
    rig = make_rig(model, factor=0.25)
    rect = rig.rectify(0.0)
    (m1x, m1y), (m2x, m2y) = rect.maps()
    assert m1x.shape == (rig.left.height, rig.left.width) and m1x.dtype == np.float32
    P_cam = points_seen_by_both(rig, seed=1)
    P_rect = transform_points(rect.T_rect_cam, P_cam)
    uv_l = rect.camera_rect("left").project(P_rect)
    uv_r = rect.camera_rect("right").project(P_rect - [rect.baseline, 0.0, 0.0])
    assert np.abs(uv_l[:, 1] - uv_r[:, 1]).max() < 1e-6  # same row in both rectified images
    raw_l = rig.left.project(P_cam)
    raw_r = rig.right.project(transform_points(rig.T_right_left, P_cam))
    for (mx, my), uv, raw in (((m1x, m1y), uv_l, raw_l), ((m2x, m2y), uv_r, raw_r)):
        w, h = rect.size
        ok = (uv[:, 0] > 0) & (uv[:, 0] < w - 1) & (uv[:, 1] > 0) & (uv[:, 1] < h - 1)
        assert ok.sum() > 100
        q = uv[ok].astype(np.float32).reshape(-1, 1, 2)
        sx = cv2.remap(mx, q[..., 0], q[..., 1], cv2.INTER_LINEAR).ravel()
        sy = cv2.remap(my, q[..., 0], q[..., 1], cv2.INTER_LINEAR).ravel()
        # bilinear interpolation of a smooth map, float32: well below a hundredth of a pixel
        assert np.abs(np.column_stack([sx, sy]) - raw[ok]).max() < 0.01
    assert rect.maps() is rect.maps()


def test_remapped_image_puts_a_point_on_the_same_row() -> None:
    rig = make_rig("plumb_bob", factor=0.25)
    rect = rig.rectify(0.0)
    (m1x, m1y), (m2x, m2y) = rect.maps()
    P = np.array([[0.1, -0.05, 2.0]])
    rows = []
    for cam, T, (mx, my) in (
        (rig.left, np.eye(4), (m1x, m1y)),
        (rig.right, rig.T_right_left, (m2x, m2y)),
    ):
        uv = cam.project(transform_points(T, P))[0]
        img = np.zeros((cam.height, cam.width), np.float32)
        u, v = np.meshgrid(np.arange(cam.width), np.arange(cam.height))
        img[:] = np.exp(-((u - uv[0]) ** 2 + (v - uv[1]) ** 2) / (2 * 1.5**2))  # a bright dot
        out = cv2.remap(img, mx, my, cv2.INTER_LINEAR)
        vv, _ = np.meshgrid(np.arange(out.shape[0]), np.arange(out.shape[1]), indexing="ij")
        rows.append((out * vv).sum() / out.sum())
    assert abs(rows[0] - rows[1]) < 0.05


def test_from_projections_rebuilds_opencv_q() -> None:
    rig = make_rig()
    rect = rig.rectify(0.0)
    again = Rectification.from_projections(rig.left, rig.right, rect.R1, rect.R2, rect.P1, rect.P2)
    assert np.allclose(again.Q, rect.Q, rtol=1e-12, atol=1e-12)


def test_alpha_one_keeps_more_of_the_image() -> None:
    rig = make_rig()
    assert rig.rectify(1.0).P1[0, 0] < rig.rectify(0.0).P1[0, 0]


def test_triangulate_nan_for_non_positive_disparity() -> None:
    rect = make_rig().rectify(0.0)
    c = rect.P1[:2, 2]
    P = triangulate(rect, [c, c], [c - [10.0, 0.0], c + [1.0, 0.0]])
    assert np.all(np.isfinite(P[0])) and np.all(np.isnan(P[1]))


def test_invalid_rigs_raise() -> None:
    rig = make_rig()
    with pytest.raises(CalibrationError, match="1292x964 but right camera is 646x482"):
        StereoRig(rig.left, rig.right.scaled(0.5), rig.T_right_left)
    bad = rig.T_right_left.copy()
    bad[:3, :3] *= 1.1
    with pytest.raises(CalibrationError, match="not orthonormal"):
        StereoRig(rig.left, rig.right, bad)
    with pytest.raises(CalibrationError, match="zero translation"):
        StereoRig(rig.left, rig.right, np.eye(4))
    fish = make_rig("equidistant")
    with pytest.raises(CalibrationError, match="mixing distortion models"):
        StereoRig(rig.left, fish.right, rig.T_right_left).rectify()
    with pytest.raises(CalibrationError, match=r"alpha must be in \[0, 1\]"):
        rig.rectify(-1.0)
    assert rig == make_rig() and hash(rig) == hash(make_rig())
    assert invert_T(rig.T_left_right) == pytest.approx(rig.T_right_left)


def test_triangulate_general_rectified_pair() -> None:
    # not what stereoRectify returns (fx' != fy', cx1 != cx2), but a valid ROS pair may be
    rig = make_rig()
    P1 = np.array([[1000.0, 0.0, 320.0, 0.0], [0.0, 990.0, 240.0, 0.0], [0.0, 0.0, 1.0, 0.0]])
    P2 = P1.copy()
    P2[0, 2], P2[0, 3] = 300.0, -1000.0 * 0.3
    rect = Rectification.from_projections(rig.left, rig.right, np.eye(3), np.eye(3), P1, P2)
    rng = np.random.default_rng(2)
    X = np.column_stack([rng.uniform(-1, 1, 40), rng.uniform(-1, 1, 40), rng.uniform(1, 5, 40)])
    Xh = np.column_stack([X, np.ones(40)])
    uv_l, uv_r = (Xh @ P.T for P in (P1, P2))
    uv_l, uv_r = uv_l[:, :2] / uv_l[:, 2:], uv_r[:, :2] / uv_r[:, 2:]
    assert np.abs(triangulate(rect, uv_l, uv_r) - X).max() < 1e-9
    Y = np.column_stack([uv_l, uv_l[:, 0] - uv_r[:, 0], np.ones(40)]) @ rect.Q.T
    assert np.abs(Y[:, :3] / Y[:, 3:] - X * [1, 990 / 1000, 1]).max() < 1e-9  # Q assumes fx = fy
