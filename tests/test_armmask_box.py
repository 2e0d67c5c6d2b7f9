"""The arm mask in a box only (tracking, issue 29): never smaller than the true arm there.

Over seeded random arm postures and boxes, the box mask at ROI resolution (half) covers every
pixel of the full-resolution exact mask in the box (the fill of the grown solids; with
`coarse_px=1`, even the full-resolution mask with its pixel margin), is not grossly larger, and
is the whole image's ROI mask there, pixel for pixel. Then a rendered approach with the arm
moving (every joint 0.003 rad per frame) is tracked as accurately as with the arm still.
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from pipevision.sim.render.approach import ApproachConfig, approach_scenes
from pipevision.sim.render.renderer import Renderer
from pipevision.sim.render.scenario import ARM_POSTURES
from pipevision.vision.frame import StereoFrame
from pipevision.vision.image.arm_views import ArmMasks
from pipevision.vision.image.armmask import ArmMaskConfig, ArmMasker
from pipevision.vision.line_tracking import LineTrackingConfig
from pipevision.vision.pipeline import Pipeline, PipelineConfig


def _cases(rig, n: int, seed: int):
    """n (q_arm, side, box at ROI resolution) with the arm near the view, boxes of any size."""
    rng = np.random.default_rng(seed)
    q0 = np.array(ARM_POSTURES["reach"])
    w, h = rig.left.width // 2, rig.left.height // 2
    for i in range(n):
        q = q0 + rng.uniform(-0.5, 0.5, 7)
        bw, bh = rng.integers(8, w), rng.integers(8, h)
        x0, y0 = rng.integers(0, w - 4), rng.integers(0, h - 4)
        box = (int(x0), int(y0), int(min(x0 + bw, w)), int(min(y0 + bh, h)))
        yield q, i % 2, box


def _full_res(mask_roi_box: np.ndarray) -> np.ndarray:
    """A ROI-resolution (half) box mask at full resolution, as the edge kernels look it up."""
    return np.repeat(np.repeat(mask_roi_box, 2, axis=0), 2, axis=1)


@pytest.mark.parametrize("seed", [0, 1])
def test_box_mask_covers_the_exact_full_resolution_mask(sim_rig, robot, seed):
    fast = ArmMasker(robot)
    exact = ArmMasker(robot, ArmMaskConfig(margin_px=0.0))  # the grown solids' fill, no dilation
    cams = (sim_rig.left, sim_rig.right)
    Ts = (None, sim_rig.T_left_right)
    seen = 0
    margin = fast.cfg.margin_px
    grow = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (int(2 * (margin + 2) + 1),) * 2)
    for q, side, box in _cases(sim_rig, 24, seed):
        cam, T = cams[side], Ts[side]
        roi_cam = cam.scaled(0.5)
        got = fast.box_mask(fast.placed(q), roi_cam, box, T, scale=0.5)
        x0, y0, x1, y1 = box
        assert got.shape == (y1 - y0, x1 - x0)
        full = exact.mask(q, cam, T, scale=1.0)
        truth = full[2 * y0 : 2 * y1, 2 * x0 : 2 * x1]
        up = _full_res(got)
        assert not (truth & ~up).any()  # every true arm pixel of the box is covered
        wide = cv2.dilate(full.astype(np.uint8), grow)[2 * y0 : 2 * y1, 2 * x0 : 2 * x1] > 0
        assert up.sum() <= wide.sum()  # not grossly larger: the margin and 2 px
        assert (up & ~wide).sum() <= 0.002 * max(up.sum(), 1)
        # the whole image's ROI mask there, pixel for pixel
        np.testing.assert_array_equal(got, fast.mask(q, roi_cam, T, scale=0.5)[y0:y1, x0:x1])
        seen += int(truth.any())
    assert seen >= 6  # the arm was in many of the boxes


def test_coarse_margin_covers_even_the_dilated_full_resolution_mask(sim_rig, robot):
    fast = ArmMasker(robot, ArmMaskConfig(coarse_px=1.0))
    plain = ArmMasker(robot)
    cams, Ts = (sim_rig.left, sim_rig.right), (None, sim_rig.T_left_right)
    for q, side, box in _cases(sim_rig, 16, 2):
        cam, T = cams[side], Ts[side]
        got = fast.box_mask(fast.placed(q), cam.scaled(0.5), box, T, scale=0.5)
        x0, y0, x1, y1 = box
        full = plain.mask(q, cam, T, scale=1.0)[2 * y0 : 2 * y1, 2 * x0 : 2 * x1]
        assert not (full & ~_full_res(got)).any()


def test_box_outside_the_arm_and_the_still_arm(sim_rig, robot):
    masker = ArmMasker(robot)
    stowed = np.array(ARM_POSTURES["stowed"])
    cam = sim_rig.left.scaled(0.5)
    assert not masker.box_mask(masker.placed(stowed), cam, (10, 10, 200, 200)).any()
    masks = ArmMasks(
        masker, (cam, sim_rig.right.scaled(0.5)), (np.eye(4), sim_rig.T_left_right), 0.5
    )
    q = np.array(ARM_POSTURES["reach"])
    box = (100, 200, 400, 480)
    first = masks.views(q)
    m1 = first[0].box(box)
    assert first[0].ms > 0 and first[0].used[box[1] : box[3], box[0] : box[2]].sum() == m1.sum()
    assert first[0].used.sum() == m1.sum()  # only the box was computed
    masks.views(q)[0].box(box)  # the same joint state again: the whole mask, once
    third = masks.views(q)
    np.testing.assert_array_equal(third[0].box(box), m1)
    assert third[0].ms < 0.2 * first[0].ms  # kept: a crop
    whole = third[0].full()
    np.testing.assert_array_equal(whole, masker.mask(q, cam, scale=0.5))


def _frames(pairs_scenes, period_s):
    return [
        StereoFrame(pair.left, pair.right, int(i * period_s * 1e9), q_arm=sc.q_arm, seq=i)
        for i, (pair, sc) in enumerate(pairs_scenes)
    ]


def _axis_error(det, truth):
    u, p = det.axis.direction, det.axis.point
    angle = float(np.degrees(np.arccos(min(1.0, abs(u @ truth.axis_dir)))))
    w = truth.axis_point - p
    return angle, float(np.linalg.norm(w - (w @ u) * u))


def test_render_then_track_with_the_arm_moving(small_rig, robot):
    renderer = Renderer(small_rig, "clear", robot=robot)
    n = 10
    runs = {}
    for name, step in (("still", 0.0), ("moving", 0.003)):
        cfg = ApproachConfig(n_frames=n, arm_from=0.3, arm_step_rad=step)
        scenes = approach_scenes(robot.T_vehicle_cam, 0, cfg)
        items = [(renderer.render(s, i), s) for i, s in enumerate(scenes)]
        tc = LineTrackingConfig(enabled=True, use_motion=False)
        p = Pipeline(small_rig, PipelineConfig(line_tracking=tc), robot=robot)
        runs[name] = (items, [p.process(f) for f in _frames(items, cfg.period_s)])
    items, moving = runs["moving"]
    _, still = runs["still"]
    assert not np.allclose(items[-1][1].q_arm, items[-2][1].q_arm)  # the arm moved
    assert sum(d.mode == "track" for d in moving) >= n - 2
    for (pair, _), dm, ds in zip(items, moving, still, strict=True):
        assert dm.detected and ds.detected
        truth = pair.truth.pipes[0]
        a_m, e_m = _axis_error(dm, truth)
        a_s, e_s = _axis_error(ds, truth)
        assert a_m < max(1.5 * a_s, a_s + 0.5) and e_m < e_s + 0.01, (a_m, a_s, e_m, e_s)
    # the moving arm's masks were computed every frame, in the band boxes only
    tracked = [d for d in moving if d.mode == "track"]
    assert all(d.times_ms["arm_mask"] > 0 for d in tracked)
    for d in tracked:
        for d2, used in zip((d.stereo2d.left, d.stereo2d.right), d.stereo2d.arm_masks, strict=True):
            if d2.diagnostics.stage == "track":  # no whole mask: zero outside the band box
                x0, y0 = d2.roi.origin
                h, w = d2.roi.mask.shape
                assert not used.sum() - used[y0 : y0 + h, x0 : x0 + w].sum()
