"""Limb and terminal lines on synthetic images with exact lines, and the helpers."""

from __future__ import annotations

import numpy as np
import pytest

from pipevision.camera import CameraModel, line_through_points
from pipevision.vision.edges.find import fit_line_robust, undistortion_table
from pipevision.vision.edges.profiles import distort_px
from pipevision.vision.edges.types import split_upper_lower, terminal_point
from pipevision.vision.image.detect2d import PipeDetector2D
from pipevision.vision.pose.true_lines import line_errors

W, H = 640, 480
PINHOLE = CameraModel(W, H, [[600.0, 0, 320.0], [0, 600.0, 240.0], [0, 0, 1]], np.zeros(5))
DISTORTED = CameraModel(
    W, H, [[600.0, 0, 322.0], [0, 601.0, 238.0], [0, 0, 1]], [-0.085, 0.062, 4e-4, -3e-4, 0.0]
)


def test_fit_line_robust_ignores_outliers():
    rng = np.random.default_rng(0)
    t = rng.uniform(-100, 100, 200)
    pts = np.column_stack([t, 0.3 * t + 7.0]) + rng.normal(0, 0.2, (200, 2))
    pts[:60] += rng.uniform(-30, 30, (60, 2))  # 30% gross outliers
    line, inl = fit_line_robust(pts, 2.0, np.array([-0.3, 1.0, -6.0]) / np.hypot(0.3, 1.0))
    true = np.array([-0.3, 1.0, -7.0]) / np.hypot(0.3, 1.0)
    ang, dist = line_errors(line, [[-100, -23], [100, 37]], true)
    assert ang < 0.05 and dist < 0.05
    assert inl[60:].mean() > 0.95


def test_undistortion_table_and_distort_px_invert_each_other():
    table = undistortion_table(DISTORTED, 0.5)
    half = DISTORTED.scaled(0.5)
    v, u = 37, 201
    xy = half.normalize([[u, v]])[0]
    np.testing.assert_allclose(
        table[v, u], DISTORTED.K[:2, :2] @ xy + DISTORTED.K[:2, 2], atol=1e-3
    )
    rng = np.random.default_rng(1)
    uv = rng.uniform([0, 0], [W - 1, H - 1], (50, 2))
    xu = DISTORTED.normalize(uv) @ DISTORTED.K[:2, :2].T + DISTORTED.K[:2, 2]
    np.testing.assert_allclose(distort_px(DISTORTED, xu), uv, atol=1e-6)


def _pipe_image(seed, p0, p1, half_w, tiles=True, shadow=True, cam=PINHOLE):
    """A yellow pipe (flat-ended bar) from p0 to p1 on a tiled floor, 2x2 supersampled.

    Drawn in the undistorted frame and warped through `cam`'s distortion. Returns the image
    and the true (upper, lower) lines and the two end lines, in the undistorted frame.
    """
    rng = np.random.default_rng(seed)
    p0, p1 = np.asarray(p0, float), np.asarray(p1, float)
    t = (p1 - p0) / np.linalg.norm(p1 - p0)
    m = np.array([-t[1], t[0]])
    ss = 2
    vv, uu = np.mgrid[0 : H * ss, 0 : W * ss]
    X = np.stack([(uu + 0.5) / ss - 0.5, (vv + 0.5) / ss - 0.5], axis=-1).reshape(-1, 2)
    if cam is not PINHOLE:  # sample the undistorted scene at each distorted sub-pixel
        xy = cam.normalize(X)
        X = xy @ cam.K[:2, :2].T + cam.K[:2, 2]
    s = (X - p0) @ m
    a = (X - p0) @ t
    L = np.linalg.norm(p1 - p0)
    inside = (np.abs(s) < half_w) & (a > 0) & (a < L)
    floor = np.array([175.0, 165.0, 110.0])  # BGR pool cyan
    img = np.tile(floor, (len(X), 1))
    if tiles:  # grout lines every 40 px, rotated 25 deg
        r = np.radians(25.0)
        q = X @ np.array([[np.cos(r), -np.sin(r)], [np.sin(r), np.cos(r)]])
        grout = (np.mod(q[:, 0], 40.0) < 2.5) | (np.mod(q[:, 1], 40.0) < 2.5)
        img[grout] = [95.0, 90.0, 60.0]
    if shadow:  # the pipe's shadow, below and beside it
        sh = (s > half_w) & (s < half_w + 9.0) & (a > 0) & (a < L + 5)
        img[sh] *= 0.6
    # pipe shading: lit yellow on one side, a dull underside (no longer yellow) on the other
    f = np.clip((s[inside] / half_w + 1.0) / 2.0, 0, 1)
    lit, dull = np.array([40.0, 185.0, 200.0]), np.array([120.0, 130.0, 120.0])
    img[inside] = (1 - f)[:, None] * lit + f[:, None] * dull
    img = img.reshape(H, ss, W, ss, 3).mean(axis=(1, 3))
    img = np.clip(img + rng.normal(0, 2.0, img.shape), 0, 255).astype(np.uint8)
    upper = line_through_points(p0 - half_w * m, p1 - half_w * m)
    lower = line_through_points(p1 + half_w * m, p0 + half_w * m)
    if upper[:2] @ m < 0:
        upper = -upper
    if lower[:2] @ m > 0:
        lower = -lower
    up, lo = split_upper_lower(upper, lower)
    end0 = np.array([t[0], t[1], -t @ p0])
    end1 = -np.array([t[0], t[1], -t @ p1])
    return img, up, lo, (end0, end1), np.array([m[0], m[1], -m @ p0])


@pytest.mark.parametrize(
    "seed, p0, p1, half_w",
    [
        (0, (120, 150), (520, 300), 14.0),
        (1, (500, 80), (200, 400), 20.0),
        (2, (80, 260), (560, 250), 9.0),
    ],
)
def test_limbs_and_terminals_on_tiles_with_shadow(seed, p0, p1, half_w):
    img, up, lo, ends, axis = _pipe_image(seed, p0, p1, half_w)
    det = PipeDetector2D(PINHOLE).detect(img)
    assert det.found, det.diagnostics.reason
    for got, true in ((det.upper, up), (det.lower, lo)):
        ang, dist = line_errors(got.line, got.endpoints, true)
        assert ang < 0.1 and dist < 0.3, (ang, dist)
        assert got.line[:2] @ true[:2] > 0.99  # same sign: the pipe on the positive side
    assert len(det.lines.terminals) == 2
    errs = sorted(
        min(np.linalg.norm(terminal_point(t.line, axis) - terminal_point(e, axis)) for e in ends)
        for t in det.lines.terminals
    )
    # known weakness: a grout line crossing just beyond an end can pull it by a few px
    assert errs[0] < 0.5 and errs[1] < 5.0, errs


def test_lens_distortion_is_undone():
    img, up, lo, _, _ = _pipe_image(3, (60, 60), (600, 200), 12.0, cam=DISTORTED)
    det = PipeDetector2D(DISTORTED).detect(img)
    assert det.found, det.diagnostics.reason
    for got, true in ((det.upper, up), (det.lower, lo)):
        ang, dist = line_errors(got.line, got.endpoints, true)
        assert ang < 0.1 and dist < 0.3, (ang, dist)


def test_arm_mask_keeps_the_arm_out_of_the_fit():
    img, up, lo, ends, axis = _pipe_image(4, (100, 240), (540, 240), 14.0)
    img[:, 300:360] = (120, 120, 125)  # a grey arm across the pipe
    img[250:262, 280:300] = (60, 60, 60)  # its dark shadow on the pipe, next to it
    arm = np.zeros((H // 2, W // 2), bool)
    arm[:, 145:185] = True
    det = PipeDetector2D(PINHOLE).detect(img, arm)
    assert det.found, det.diagnostics.reason
    for got, true in ((det.upper, up), (det.lower, lo)):
        ang, dist = line_errors(got.line, got.endpoints, true)
        assert ang < 0.1 and dist < 0.3
    # the terminals beside the arm are not claimed; both true ends are far from it
    assert len(det.lines.terminals) == 2


def test_grout_lines_alone_give_no_pipe():
    img, *_ = _pipe_image(5, (100, 240), (540, 240), 14.0)
    floor = _pipe_image(5, (-100, -100), (-90, -100), 1.0)[0]  # the pipe out of view
    det = PipeDetector2D(PINHOLE).detect(floor)
    assert not det.found and det.diagnostics.stage == "roi"
    assert "no ROI" in det.diagnostics.reason
