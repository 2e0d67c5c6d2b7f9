"""The tracking mode's compiled kernels against independent references.

The bilinear sampler against `cv2.remap`, the normal-equation quadratic against numpy's least
squares, the helpers against numpy; on renders at 323x241 (calib/sim scaled by 0.25) the
compiled band pass against `profiles.profile_edges`, a whole tracked image against the numpy
code it replaces (the same lines), and the tracked lines against the renderer's true lines.
"""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np
import pytest

import pipevision.vision.edges.band_search as band_search
from pipevision.sim.render.approach import ApproachConfig, approach_scenes
from pipevision.sim.render.renderer import Renderer
from pipevision.vision.edges import band_kernels as bk
from pipevision.vision.edges import band_terminals as bt
from pipevision.vision.edges import kernels as kern
from pipevision.vision.edges.band_passes import lens_of
from pipevision.vision.edges.band_search import PredictedLines
from pipevision.vision.edges.limbs import roi_points
from pipevision.vision.edges.line_geometry import angle_between_lines_deg
from pipevision.vision.edges.profiles import SearchFrame, profile_edges
from pipevision.vision.edges.types import EdgeConfig
from pipevision.vision.image.detect2d import PipeDetector2D
from pipevision.vision.pose.true_lines import axis_in_camera, true_limb_lines


def test_bilinear_samples_are_cv2_remaps():
    rng = np.random.default_rng(0)
    img = rng.integers(0, 256, (60, 80, 3), dtype=np.uint8)
    uv = np.stack([rng.uniform(0, 79, (400, 25)), rng.uniform(0, 59, (400, 25))], -1)
    uv[0, :4] = [[0, 0], [79, 59], [79, 10.5], [3.25, 59]]  # corners and the last row/column
    uv = uv.astype(np.float32)
    ref = cv2.remap(img, uv, None, cv2.INTER_LINEAR).astype(int)
    got = bk.sample_bilinear(img, uv).astype(int)
    assert np.abs(got - ref).max() <= 1  # a tie rounded the other way
    assert (got == ref).mean() > 0.9999
    outside = np.array([[[-0.5, 3.0], [80.0, 3.0]]], np.float32)
    assert not bk.sample_bilinear(img, outside).any()


def test_normal_equation_quadratic_is_numpys_least_squares():
    rng = np.random.default_rng(1)
    for _ in range(20):
        x = rng.uniform(-40.0, 40.0, 13)
        y = 3e-3 * x**2 - 0.2 * x + 5.0 + rng.normal(0.0, 0.3, 13)
        w = rng.uniform(0.0, 1.0, 13)
        coef, ok = bk.solve_quadratic(x, y, w)
        sw = np.sqrt(w)
        ref = np.linalg.lstsq(np.column_stack([x**2, x, np.ones(13)]) * sw[:, None], y * sw)[0]
        assert ok and np.allclose(coef, ref, rtol=1e-9, atol=1e-10)
        y[[2, 7]] += 10.0  # outliers: the Tukey fit keeps the detection's result
        c_ne, inl_ne = bk.tukey_quadratic_ne(x, y, 1.5)
        c_ls, inl_ls = kern.tukey_quadratic(x, y, 1.5)
        assert np.allclose(c_ne, c_ls, rtol=1e-8, atol=1e-9) and np.array_equal(inl_ne, inl_ls)
        assert not inl_ne[2] and not inl_ne[7]
    _, ok = bk.solve_quadratic(np.array([1.0, 1.0, 2.0]), np.zeros(3), np.ones(3))
    assert not ok  # two distinct abscissae: no parabola


def test_compiled_helpers_match_numpy():
    for start, stop, step in ((-37.3, 52.1, 2.0), (-46.0, 6.0 + 1e-9, 2.0), (-7.0, 7.01, 0.5)):
        assert np.array_equal(bt._arange(start, stop, step), np.arange(start, stop, step))
    rng = np.random.default_rng(2)
    mask = rng.uniform(size=(90, 120)) < 0.7
    lut = rng.uniform(0.0, 500.0, (90, 120, 2)).astype(np.float32)
    vs, us = np.nonzero(mask)
    step = len(us) // 6000
    assert np.array_equal(roi_points(mask, lut), lut[vs, us][:: max(step, 1)].astype(float))
    assert np.array_equal(roi_points(mask.view(np.uint8) * 255, lut), roi_points(mask, lut))
    step = len(us) // 1000
    assert step > 1 and np.array_equal(kern.mask_points(mask, lut, 1000), lut[vs, us][::step])
    # mask_at: a box of a mask looks up as the whole mask does
    frame = SearchFrame(np.zeros((180, 240, 3), np.uint8), np.ones(3), None, 0.5, mask, None)
    uv = rng.uniform(-5.0, 245.0, (500, 2))
    at = np.array([30, 20, 120, 90], np.int64)
    box = np.ascontiguousarray(mask[20:70, 30:100])
    whole = np.zeros_like(mask)
    whole[20:70, 30:100] = box
    got = [bk.mask_at(box, at, u, v, 0.5) for u, v in uv]
    assert np.array_equal(got, frame.lookup(whole, uv))
    placed = dataclasses.replace(frame, roi=box, roi_at=(30, 20, 120, 90))  # SearchFrame's own
    assert np.array_equal(placed.roi_lookup(uv), frame.lookup(whole, uv))
    assert np.array_equal(frame.roi_lookup(uv), frame.lookup(mask, uv))


def test_nan_pixels_look_up_nothing():
    """A NaN pixel (from degenerate lines) indexes no memory: int(NaN) is undefined in numba
    (it gives -2**63, an index far outside the mask)."""
    rng = np.random.default_rng(4)
    mask = rng.uniform(size=(48, 64)) < 0.3
    uv = rng.uniform(0.0, 127.0, (6, 5, 2))
    clean = kern.rows_touching(mask, uv, 0.5)
    uv[2, 3, 0] = uv[4, 0, 1] = np.nan
    got = kern.rows_touching(mask, uv, 0.5)
    assert got[2] and got[4]  # dropped: no pixel to test
    keep = [0, 1, 3, 5]
    assert np.array_equal(got[keep], clean[keep])
    at = np.array([0, 0, 64, 48], np.int64)
    assert not bk.mask_at(np.ones((48, 64), bool), at, np.nan, 10.0, 0.5)
    assert bk.mask_at(np.ones((48, 64), bool), at, 10.0, 10.0, 0.5)
    # the end region of a terminal: inside (0), by the arm (3), NaN (2, as outside the image)
    lens, D, par = np.array([100.0, 100.0, 64.0, 48.0]), np.zeros(5), np.array([0, 8, 1, 3, 2.0])
    for arm_on, a_end, code in ((False, 0.0, 0), (True, 0.0, 3), (True, np.nan, 2)):
        arm = np.full((48, 64), arm_on)
        frame_oa = np.array([40.0, 48.0, 1.0, 0.0, 0.0, 1.0, a_end])
        got_code = bt._end_checks((96, 128), lens, D, arm, True, 0.5, frame_oa, (0.0, 6.0), par)
        assert got_code == code, (arm_on, a_end)


@pytest.fixture(scope="module")
def two_frames(small_rig, robot):
    """Frames 4 and 5 of an approach (the arm stowed) and their renderer truth."""
    renderer = Renderer(small_rig, "clear", robot=robot)
    scenes = approach_scenes(robot.T_vehicle_cam, 0, ApproachConfig(n_frames=6))
    return [renderer.render(scenes[i], i) for i in (4, 5)]


def _prediction(det, band_px: float = 5.0, terminals: bool = True) -> PredictedLines:
    """The next frame's prediction: the lines of this one (the camera moves ~1 px a frame);
    a wide band (the first tracked frame) and no terminals run the other branches."""
    lines = det.lines
    extent = np.vstack([lines.upper.endpoints, lines.lower.endpoints])
    terms = tuple(t.line for t in lines.terminals) if terminals else ()
    return PredictedLines((lines.upper.line, lines.lower.line), terms, extent, band_px)


def test_band_pass_is_the_detections_profile_pass(small_rig, two_frames):
    cam = small_rig.left
    d = PipeDetector2D(cam).detect(two_frames[0].left)
    assert d.found
    up = d.lines.upper
    roi = d.roi.mask
    frame = SearchFrame(two_frames[1].left, d.diagnostics.gains, cam, 0.5, roi, None)
    cfg = EdgeConfig()
    foot = up.points - (up.points @ up.line[:2] + up.line[2])[:, None] * up.line[:2]
    normals = np.repeat(up.line[None, :2], len(foot), axis=0)
    ref = profile_edges(frame, foot, normals, (-5.0, 5.0), cfg, None, True)
    k = np.arange(-5.0 - 1.0, 5.0 + 1.0 + 1e-9, 0.5)
    lens, D = lens_of(cam)
    got = bk.band_pass(
        frame.bgr, frame.gains.astype(np.float32), lens, D, foot, normals, np.zeros(len(foot)),
        k, np.zeros((1, 1), bool), False, 0.5, cfg.min_chroma, True,
    )  # fmt: skip
    assert ref[2].sum() > 20 and np.array_equal(got[2], ref[2])
    assert np.abs(got[0] - ref[0])[ref[2]].max() < 1e-3
    assert np.allclose(got[1][ref[2]], ref[1][ref[2]], rtol=1e-4)


@pytest.mark.parametrize("band_px, terminals", [(5.0, True), (14.0, False)])
def test_a_tracked_image_is_the_numpy_search(
    small_rig, two_frames, monkeypatch, band_px, terminals
):
    """The compiled searches give the lines of the code they replace (the equidistant path):
    a narrow band with predicted terminals, and a wide band (the first tracked frame's) whose
    terminals are searched as the detection does."""
    f0, f1 = two_frames
    cases = [(small_rig.left, f0.left, f1.left, False),
             (small_rig.right, f0.right, f1.right, False),
             (small_rig.left, f0.left, f1.left, True)]  # fmt: skip
    points = []
    for cam, img0, img1, with_arm in cases:
        det = PipeDetector2D(cam)
        d0 = det.detect(img0)
        pred, gains = _prediction(d0, band_px, terminals), d0.diagnostics.gains
        arm = None
        if with_arm:  # a block over the pipe's middle: the arm tests of the stations and ends
            arm = np.zeros(d0.roi.mask.shape, bool)
            u, v = (pred.extent.mean(axis=0) * 0.5).astype(int)
            arm[v - 6 : v + 6, u - 6 : u + 6] = True
        fast = det.track(img1, arm, pred, gains=gains)
        with monkeypatch.context() as mp:
            mp.setattr(band_search, "compiled", lambda camera: False)
            slow = det.track(img1, arm, pred, gains=gains)
        assert fast.found and slow.found and fast.roi.origin != (0, 0)
        assert slow.roi.origin == fast.roi.origin
        a, b = fast.lines, slow.lines
        for la, lb in ((a.upper, b.upper), (a.lower, b.lower)):
            assert np.allclose(la.line, lb.line, atol=1e-9) and la.n_points == lb.n_points
        assert len(a.terminals) == len(b.terminals) >= 1
        for ta, tb in zip(a.terminals, b.terminals, strict=True):
            assert np.allclose(ta.line, tb.line, atol=1e-6)
        np.testing.assert_array_equal(fast.roi.mask, slow.roi.mask)
        whole = fast.roi.whole_mask(d0.roi.mask.shape)
        assert whole.shape == d0.roi.mask.shape and whole.sum() == fast.roi.mask.sum()
        points.append(a.upper.n_points + a.lower.n_points)
    assert points[2] < points[0]  # the arm block took stations away


def test_tracked_limbs_are_the_true_lines(small_rig, two_frames):
    truth = two_frames[1].truth
    pipe = truth.pipes[0]
    for cam, T, i0, i1 in ((small_rig.left, np.eye(4), two_frames[0].left, two_frames[1].left),
                           (small_rig.right, small_rig.T_right_left, two_frames[0].right,
                            two_frames[1].right)):  # fmt: skip
        det = PipeDetector2D(cam)
        d0 = det.detect(i0)
        d1 = det.track(i1, None, _prediction(d0), gains=d0.diagnostics.gains)
        assert d1.found and d1.diagnostics.stage == "track"
        pt, dt = axis_in_camera(T, pipe.axis_point, pipe.axis_dir)
        true = true_limb_lines(cam.K, pt, dt, pipe.radius)
        for limb in (d1.lines.upper, d1.lines.lower):
            mid = limb.endpoints.mean(axis=0)
            best = min(true, key=lambda tl: abs(tl @ np.append(mid, 1.0)))
            assert angle_between_lines_deg(best, limb.line) < 0.5
            assert abs(best @ np.append(mid, 1.0)) < 1.0  # px, at the limb's middle
