"""The compiled edge kernels against independent references.

The bilinear sampler against `cv2.remap`, the lens model against `pipevision.lens`, the
normal-equation quadratic against numpy's least squares, the helpers against numpy; on renders
at 323x241 (calib/sim scaled by 0.25) a tracked image against the detection of the same image,
and the tracked lines against the renderer's true lines.
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from pipevision.camera import CameraModel
from pipevision.sim.render.approach import ApproachConfig, approach_scenes
from pipevision.sim.render.renderer import Renderer
from pipevision.vision.edges import band_fits as bf
from pipevision.vision.edges import band_kernels as bk
from pipevision.vision.edges import band_terminals as bt
from pipevision.vision.edges import kernels as kern
from pipevision.vision.edges.band_search import PredictedLines
from pipevision.vision.edges.limbs import roi_points
from pipevision.vision.edges.profiles import SearchFrame, distort_px, settings_of
from pipevision.vision.edges.types import EdgeConfig, angle_between_lines_deg
from pipevision.vision.image.detect2d import PipeDetector2D
from pipevision.vision.pose.true_lines import axis_in_camera, true_limb_lines


def test_bilinear_samples_are_cv2_remaps():
    rng = np.random.default_rng(0)
    img = rng.integers(0, 256, (60, 80, 3), dtype=np.uint8)
    uv = np.stack([rng.uniform(0, 79, (400, 250)), rng.uniform(0, 59, (400, 250))], -1)
    uv[0, :4] = [[0, 0], [79, 59], [79, 10.5], [3.25, 59]]  # corners and the last row/column
    uv = uv.astype(np.float32)
    ref = cv2.remap(img, uv, None, cv2.INTER_LINEAR).astype(int)
    got = kern.sample_bilinear(img, uv).astype(int)
    assert np.abs(got - ref).max() <= 1  # a tie rounded the other way
    assert (got == ref).mean() > 0.9999
    outside = np.array([[[-0.5, 3.0], [80.0, 3.0]]], np.float32)
    assert not kern.sample_bilinear(img, outside).any()


@pytest.mark.parametrize(
    "model, D",
    [("plumb_bob", [-0.085, 0.062, 4e-4, -3e-4, 0.01]),
     ("rational_polynomial", [-0.085, 0.062, 4e-4, -3e-4, 0.01, 0.02, -0.01, 0.003]),
     ("equidistant", [-0.05, 0.02, -0.01, 0.002])],
)  # fmt: skip
def test_the_kernels_lens_is_the_cameras(model, D):
    cam = CameraModel(640, 480, [[600.0, 0, 322.0], [0, 601.0, 238.0], [0, 0, 1]], D, model)
    xu = np.random.default_rng(3).uniform([-50, -50], [690, 530], (200, 2))
    xy = (xu - cam.K[:2, 2]) / [cam.fx, cam.fy]
    ref = cam.distort(xy) * [cam.fx, cam.fy] + cam.K[:2, 2]
    np.testing.assert_allclose(distort_px(cam, xu), ref, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(distort_px(cam, xu[None, :, :])[0], distort_px(cam, xu))


def _lstsq_tukey(x, y, tukey):
    """numpy's weighted least squares in the Tukey loop of `band_fits.tukey_quadratic`."""
    A, w = np.column_stack([x**2, x, np.ones(len(x))]), np.ones(len(x))
    for _ in range(6):
        coef = np.linalg.lstsq(A * np.sqrt(w)[:, None], y * np.sqrt(w))[0]
        w = np.maximum(1.0 - ((y - A @ coef) / tukey) ** 2, 0.0) ** 2
        if w.sum() < 3:
            break
    return coef, np.abs(y - A @ coef) < tukey


def test_normal_equation_quadratic_is_numpys_least_squares():
    rng = np.random.default_rng(1)
    for _ in range(20):
        x = rng.uniform(-40.0, 40.0, 13)
        y = 3e-3 * x**2 - 0.2 * x + 5.0 + rng.normal(0.0, 0.3, 13)
        w = rng.uniform(0.0, 1.0, 13)
        coef, ok = bf.solve_quadratic(x, y, w)
        sw = np.sqrt(w)
        ref = np.linalg.lstsq(np.column_stack([x**2, x, np.ones(13)]) * sw[:, None], y * sw)[0]
        assert ok and np.allclose(coef, ref, rtol=1e-9, atol=1e-10)
        y[[2, 7]] += 10.0  # outliers
        c_ne, inl_ne = bf.tukey_quadratic(x, y, 1.5)
        c_ls, inl_ls = _lstsq_tukey(x, y, 1.5)
        assert np.allclose(c_ne, c_ls, rtol=1e-8, atol=1e-9) and np.array_equal(inl_ne, inl_ls)
        assert not inl_ne[2] and not inl_ne[7]
    _, ok = bf.solve_quadratic(np.array([1.0, 1.0, 2.0]), np.zeros(3), np.ones(3))
    assert not ok  # two distinct abscissae: no parabola


def _lookup(mask, uv, scale):
    """The ROI-resolution pixels of `mask` nearest to full-resolution pixels uv (numpy)."""
    h, w = mask.shape
    u = np.clip(np.rint((uv[..., 0] + 0.5) * scale - 0.5), 0, w - 1).astype(int)
    v = np.clip(np.rint((uv[..., 1] + 0.5) * scale - 0.5), 0, h - 1).astype(int)
    return mask[v, u]


def test_compiled_helpers_match_numpy():
    for start, stop, step in ((-37.3, 52.1, 2.0), (-46.0, 6.0 + 1e-9, 2.0), (-7.0, 7.01, 0.5)):
        assert np.array_equal(bk.arange(start, stop, step), np.arange(start, stop, step))
    rng = np.random.default_rng(2)
    mask = rng.uniform(size=(90, 120)) < 0.7
    lut = rng.uniform(0.0, 500.0, (90, 120, 2)).astype(np.float32)
    vs, us = np.nonzero(mask)
    step = len(us) // 6000
    assert np.array_equal(roi_points(mask, lut), lut[vs, us][:: max(step, 1)].astype(float))
    assert np.array_equal(roi_points(mask.view(np.uint8) * 255, lut), roi_points(mask, lut))
    step = len(us) // 1000
    assert step > 1 and np.array_equal(bk.mask_points(mask, lut, 1000), lut[vs, us][::step])
    # mask_at and in_roi: a box of a mask looks up as the whole mask does
    uv = rng.uniform(-5.0, 245.0, (500, 2))
    at = np.array([30, 20, 120, 90], np.int64)
    box = np.ascontiguousarray(mask[20:70, 30:100])
    whole = np.zeros_like(mask)
    whole[20:70, 30:100] = box
    got = [bk.mask_at(box, at, u, v, 0.5) for u, v in uv]
    assert np.array_equal(got, _lookup(whole, uv, 0.5))
    cam = CameraModel(240, 180, [[200.0, 0, 120], [0, 200.0, 90], [0, 0, 1]], np.zeros(5))
    bgr = np.zeros((180, 240, 3), np.uint8)
    placed = SearchFrame(bgr, np.ones(3), cam, 0.5, box, None, None, (30, 20, 120, 90))
    assert np.array_equal(bk.in_roi(placed.image, uv), _lookup(whole, uv, 0.5))


def test_settings_and_outcomes_are_named():
    cfg = EdgeConfig(min_points=9, tukey_px=1.25, terminal_span=0.4)
    s = settings_of(cfg)
    assert all(getattr(s, name) == getattr(cfg, name) for name in s._fields)
    assert set(bk.REASONS) == set(bk.Outcome) - {bk.Outcome.FOUND}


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
    # the end region of a terminal: inside, by the arm, NaN (as outside the image)
    cam = CameraModel(128, 96, [[100.0, 0, 64], [0, 100.0, 48], [0, 0, 1]], np.zeros(5))
    s = settings_of(EdgeConfig(terminal_search_px=8.0, terminal_search_width=1.0,
                               border_px=3.0, arm_px=2.0))  # fmt: skip
    bgr = np.zeros((96, 128, 3), np.uint8)
    cases = ((False, 0.0, bk.Outcome.FOUND), (True, 0.0, bk.Outcome.NEAR_ARM),
             (True, np.nan, bk.Outcome.AT_BORDER))  # fmt: skip
    for arm_on, a_end, code in cases:
        im = SearchFrame(bgr, np.ones(3), cam, 0.5, mask, np.full((48, 64), arm_on)).image
        oa = np.array([40.0, 48.0, 1.0, 0.0, 0.0, 1.0, a_end])
        assert bt._end_checks(im, oa, 0.0, 6.0, s) == code, (arm_on, a_end)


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


@pytest.mark.parametrize("band_px, terminals", [(5.0, True), (14.0, False)])
def test_a_tracked_image_is_its_detection(small_rig, two_frames, band_px, terminals):
    """The tracked search makes the detection's passes: near its prediction it finds the
    lines the detection finds in the same image, to the stations' and passes' differences
    (a narrow band with predicted terminals, and
    a wide band, the first tracked frame's, whose terminals are searched as the detection
    does; with an arm block over the pipe's middle, the stations' and ends' arm tests)."""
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
        if with_arm:
            arm = np.zeros(d0.roi.mask.shape, bool)
            u, v = (pred.extent.mean(axis=0) * 0.5).astype(int)
            arm[v - 6 : v + 6, u - 6 : u + 6] = True
        fast = det.track(img1, arm, pred, gains=gains)
        full = det.detect(img1, arm)
        assert fast.found and full.found and fast.roi.origin != (0, 0)
        a, b = fast.lines, full.lines
        for la, lb in ((a.upper, b.upper), (a.lower, b.lower)):
            mid = la.endpoints.mean(axis=0)
            assert angle_between_lines_deg(la.line, lb.line) < 1.0
            assert abs(lb.line @ np.append(mid, 1.0)) < 0.5  # px
        assert len(a.terminals) == len(b.terminals) >= 1
        for ta in a.terminals:
            mid = ta.endpoints.mean(axis=0)
            assert min(abs(tb.line @ np.append(mid, 1.0)) for tb in b.terminals) < 1.0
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
