"""The 2D stages on full-resolution renders against the renderer's true limbs."""

from __future__ import annotations

import dataclasses
import time

import numpy as np
import pytest
from conftest import make_scene

from pipevision.errors import ImageError
from pipevision.sim.render.renderer import Renderer
from pipevision.transforms import invert_T
from pipevision.vision.edges.types import terminal_point
from pipevision.vision.image.detect2d import Detect2DConfig, PipeDetector2D, StereoDetector2D
from pipevision.vision.image.roi import RoiConfig
from pipevision.vision.pose.true_lines import (
    axis_in_camera,
    line_errors,
    true_axis_line,
    true_limb_lines,
    true_terminal_line,
)

# seed, condition, scenario overrides: tiles everywhere; the last two have the arm over the pipe
CASES = [
    (11, "clear", {}),
    (12, "night", {}),
    (13, "slightly_turbid", {}),
    (14, "clear", {"arm": "reach", "under_gripper": True}),
    (15, "slightly_turbid", {"arm": "reach", "under_gripper": True}),
]


@pytest.fixture(scope="module")
def renders(sim_rig, robot):
    out = {}
    renderers: dict[str, Renderer] = {}
    for seed, cond, cfg in CASES:
        r = renderers.setdefault(cond, Renderer(sim_rig, cond, robot=robot))
        scene = make_scene(robot, seed, floor_kind="tiles", **cfg)
        out[seed] = (scene, r.render(scene, seed))
    return out


@pytest.fixture(scope="module")
def detector(sim_rig, robot):
    return StereoDetector2D(sim_rig, robot)


def _truth_lines(pair, side):
    cam = pair.rig.left if side == "left" else pair.rig.right
    T = np.eye(4) if side == "left" else invert_T(pair.truth.T_cam_right)
    pt = pair.truth.pipes[0]
    ap, ad = axis_in_camera(T, pt.axis_point, pt.axis_dir)
    ends = [T[:3, :3] @ e + T[:3, 3] for e in pt.end_points]
    return cam, ap, ad, pt.radius, ends


@pytest.mark.parametrize("seed", [c[0] for c in CASES])
def test_long_edges_match_the_true_limbs(renders, detector, seed):
    scene, pair = renders[seed]
    occluded = dict((c[0], c[2]) for c in CASES)[seed].get("under_gripper", False)
    # the arm over the pipe leaves short, shadowed pieces of a limb: looser bounds there
    max_ang, max_dist = (1.0, 2.0) if occluded else (0.2, 1.0)
    det = detector.detect(pair.left, pair.right, scene.q_arm)
    for side, d in (("left", det.left), ("right", det.right)):
        assert d.found, (side, d.diagnostics.reason)
        cam, ap, ad, r, _ = _truth_lines(pair, side)
        up, lo = true_limb_lines(cam.K, ap, ad, r)
        for got, true in ((d.upper, up), (d.lower, lo)):
            ang, dist = line_errors(got.line, got.endpoints, true)
            assert ang < max_ang and dist < max_dist, (side, ang, dist)
            assert got.line[:2] @ true[:2] > 0.999  # signed: the pipe on the positive side
            assert got.n_points >= 30 and got.rms_px < 1.0


def test_terminals_lie_on_the_true_end(renders, detector):
    scene, pair = renders[11]
    det = detector.detect(pair.left, pair.right, scene.q_arm)
    n = 0
    for side, d in (("left", det.left), ("right", det.right)):
        cam, ap, ad, r, ends = _truth_lines(pair, side)
        axis = true_axis_line(cam.K, ap, ad)
        true_pts = [
            terminal_point(true_terminal_line(cam.K, e, ad if i else -ad, r), axis)
            for i, e in enumerate(ends)
        ]
        for term in d.lines.terminals:
            err = min(np.linalg.norm(terminal_point(term.line, axis) - p) for p in true_pts)
            assert err < 2.0
            n += 1
    assert n >= 2


def test_arm_mask_matters_when_the_arm_covers_the_pipe(renders, detector):
    scene, pair = renders[14]
    masks = detector.arm_masks(scene.q_arm, scene.q_fingers)
    for m, ct in zip(masks, (pair.truth.left, pair.truth.right), strict=True):
        truth_small = ct.arm_mask[::2, ::2]
        assert (m & truth_small).sum() > 0.99 * truth_small.sum()
    # no terminal is claimed next to the gripper, where the pipe is cut by the arm
    det = detector.detect(pair.left, pair.right, scene.q_arm)
    for d, m in ((det.left, masks[0]), (det.right, masks[1])):
        for term in d.lines.terminals:
            mid = term.endpoints.mean(axis=0) / 2.0
            v, u = int(mid[1]), int(mid[0])
            assert not m[max(v - 5, 0) : v + 5, max(u - 5, 0) : u + 5].any()


def test_no_pipe_no_detection_and_the_reason(sim_rig, robot, renders):
    scene, _ = renders[11]
    empty = dataclasses.replace(scene, pipes=())
    pair = Renderer(sim_rig, "clear", robot=robot).render(empty, 11)
    det = StereoDetector2D(sim_rig, robot).detect(pair.left, pair.right, empty.q_arm)
    for d in (det.left, det.right):
        assert not d.found and d.lines is None
        assert d.diagnostics.stage == "roi" and d.diagnostics.reason.startswith("no ROI")
        # roi.mode "auto": the stereo height ROI was tried too, and says why it found nothing
        assert set(d.diagnostics.times_ms) == {"resize", "grey", "roi", "shape"}
        assert "; shape: no shape ROI" in d.diagnostics.reason


def test_edge_stage_reports_why(renders, sim_rig):
    _, pair = renders[11]
    cfg = Detect2DConfig(edges=dataclasses.replace(Detect2DConfig().edges, min_points=10**6))
    d = PipeDetector2D(sim_rig.left, cfg).detect(pair.left)
    assert not d.found and d.diagnostics.stage == "edges"
    assert "no edge pair" in d.diagnostics.reason and "profiles" in d.diagnostics.reason
    # the MARIS band (saturation >= 63) still holds this slightly turbid pipe, at the true
    # limbs; a band that no pipe pixel passes fails at the ROI stage and says so
    _, turbid = renders[13]
    d = PipeDetector2D(sim_rig.left, Detect2DConfig(roi=RoiConfig.maris())).detect(turbid.left)
    assert d.found, d.diagnostics.reason
    cam, ap, ad, r, _ = _truth_lines(turbid, "left")
    for got, true in zip((d.upper, d.lower), true_limb_lines(cam.K, ap, ad, r), strict=True):
        ang, dist = line_errors(got.line, got.endpoints, true)
        assert ang < 0.5 and dist < 2.0, (ang, dist)
    washed_out = dataclasses.replace(RoiConfig.maris(), sat_min=255)
    d = PipeDetector2D(sim_rig.left, Detect2DConfig(roi=washed_out)).detect(turbid.left)
    assert not d.found and d.diagnostics.stage == "roi"
    assert d.diagnostics.reason.startswith("no ROI") and "px" in d.diagnostics.reason


def test_stage_times_and_diagnostics(renders, detector):
    scene, pair = renders[12]
    t0 = time.perf_counter()
    det = detector.detect(pair.left, pair.right, scene.q_arm)
    wall_ms = (time.perf_counter() - t0) * 1e3
    diag = det.left.diagnostics
    assert diag.reason is None and diag.blob_index == 0 and diag.n_blobs >= 1
    assert set(diag.times_ms) == {"resize", "grey", "roi", "edges"}
    # every stage timed, the stages of both images and the arm mask within the wall clock
    per_image = [sum(d.diagnostics.times_ms.values()) for d in (det.left, det.right)]
    assert all(np.isfinite(v) and v > 0 for v in diag.times_ms.values())
    assert sum(per_image) + det.arm_mask_ms <= wall_ms
    assert diag.gains.shape == (3,) and diag.gains.min() == pytest.approx(1.0)


def test_wrong_image_size_raises(sim_rig):
    det = PipeDetector2D(sim_rig.left)
    with pytest.raises(ImageError, match="1292x964"):
        det.detect(np.zeros((480, 640, 3), np.uint8))
    with pytest.raises(ImageError, match="arm mask"):
        det.detect(np.zeros((964, 1292, 3), np.uint8), np.zeros((10, 10), bool))


def test_sparse_gains_leave_the_arm_out(small_rig):
    """The tracked path's grey-world gains from every 8th pixel, the arm mask (at ROI resolution)
    sampled at those pixels, against np.ix_'s open mesh and grey_world_gains as the reference."""
    from dataclasses import replace

    from pipevision.vision.image.color import grey_world_gains

    det = PipeDetector2D(small_rig.left)
    cam = small_rig.left
    rng = np.random.default_rng(3)
    bgr = rng.integers(0, 255, (cam.height, cam.width, 3), dtype=np.uint8)
    arm = np.zeros((det.roi_camera.height, det.roi_camera.width), bool)
    arm[: arm.shape[0] // 2, : arm.shape[1] // 3] = True
    bgr[: cam.height // 2, : cam.width // 3] = (255, 0, 0)  # the arm: saturated blue
    sub = bgr[::8, ::8]
    rows = np.minimum(np.arange(sub.shape[0]) * 8 * arm.shape[0] // cam.height, arm.shape[0] - 1)
    cols = np.minimum(np.arange(sub.shape[1]) * 8 * arm.shape[1] // cam.width, arm.shape[1] - 1)
    want = grey_world_gains(sub, replace(det.cfg.grey, stride_px=1), ~arm[np.ix_(rows, cols)])
    for _ in range(2):  # the second call reuses the cached index
        assert np.array_equal(det._sparse_gains(bgr, arm), want)
    with_arm = grey_world_gains(sub, replace(det.cfg.grey, stride_px=1))
    assert not np.allclose(with_arm, want)  # the arm's blue would have tinted the gains
