"""The colour-free path's edge test and ROI (issue 25): a shaded white pipe's rim, a pipe along
the baseline, a vehicle part seen by one camera.

Renders as `tools/bench_any_pipe.py` makes them (calib/sim binned 2x2 to 646x482, matte pipes,
`random_scene` seeds of its tables), default settings unless a test turns one fix off.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from conftest import make_scene
from test_any_pipe import axis_errors, found

from pipevision.errors import ConfigError
from pipevision.sim.render.renderer import Renderer
from pipevision.vision.edges import kernels as kern
from pipevision.vision.edges.rim import rim_onset
from pipevision.vision.frame import StereoFrame
from pipevision.vision.image.detect2d import Detect2DConfig
from pipevision.vision.image.shape_roi import ShapeRoiConfig, ShapeRoiFinder
from pipevision.vision.pipeline import Pipeline, PipelineConfig
from pipevision.vision.pose.true_lines import true_limb_lines

# -- the rim kernel on a synthetic profile ---------------------------------------------------

STEP = 0.5
K = np.arange(-8.0, 8.0 + 1e-9, STEP)  # profile offsets [px], into the pipe


def _edge(brightness: np.ndarray, fraction: float) -> float:
    """The offset [px] of the largest gradient peak of a grey profile, after `rim_onset`."""
    raw = np.repeat(np.clip(np.rint(brightness), 0, 255).astype(np.uint8)[None, :, None], 3, 2)
    vals, g = kern.colour_gradients(raw, np.ones(3, np.float32), STEP)
    allowed = np.ones(g.shape, bool)
    kg = K[2:-2]
    pos, _, ok = kern.pick_peaks(kg, g, kern.MAX, 1.0, 2, 0.0, allowed, False)
    assert ok[0]
    rim_onset(kg, g, vals, pos, ok, fraction, 3.0)
    return float(pos[0])


def _shaded_pipe(floor: float) -> np.ndarray:
    """A floor of `floor` grey, the pipe from k = 0: darkest at its rim, sqrt shading inside."""
    inside = 120.0 + 70.0 * np.sqrt(np.clip(K, 0.0, 4.0) / 4.0)
    return np.where(K < 0.0, floor, inside)


def test_a_ramp_edge_inside_a_dark_rim_moves_to_the_rim():
    prof = _shaded_pipe(floor=150.0)  # the floor brighter than the rim
    assert _edge(prof, 0.0) > 0.4  # the largest gradient: the shading ramp inside the pipe
    assert abs(_edge(prof, 0.25)) < 0.4  # the rim, where the pipe begins


def test_an_edge_without_a_valley_stays():
    dark_floor = _shaded_pipe(floor=60.0)  # the pipe brighter than its floor: a plain step
    assert _edge(dark_floor, 0.25) == pytest.approx(_edge(dark_floor, 0.0))
    grout = _shaded_pipe(floor=150.0) - 3.0 * (np.abs(K + 5.0) < 0.6)  # a faint line, no rim
    flat = np.where(K < 0.0, 121.0, grout)  # the floor as dark as the rim: no darkening
    assert _edge(flat, 0.25) == pytest.approx(_edge(flat, 0.0))


def test_the_colour_path_has_no_rim_test():
    assert Detect2DConfig().edges.rim_onset == 0.0
    assert ShapeRoiConfig().edge_rim > 0.0


@pytest.mark.parametrize(
    "field", ["edge_rim", "retry_width_px", "retry_min_area_px", "retry_margin_px"]
)
def test_bad_shape_settings_are_config_errors(field):
    with pytest.raises(ConfigError, match=field):
        ShapeRoiConfig(**{field: -1})


@pytest.mark.parametrize("field", ["retry_min_area_px", "retry_margin_px"])
def test_a_fractional_retry_setting_is_a_config_error(field):
    with pytest.raises(ConfigError, match=field):
        ShapeRoiConfig(**{field: 1.5})


@pytest.mark.parametrize("value", [-0.5, float("nan"), "0.25"])
@pytest.mark.parametrize("field", ["rim_onset", "rim_reach_px"])
def test_bad_rim_settings_are_config_errors(field, value):
    """A negative rim setting would turn the test off without a word; a NaN or a text too."""
    from pipevision.vision.edges.types import EdgeConfig

    with pytest.raises(ConfigError, match=f"edges.{field}"):
        EdgeConfig(**{field: value})


@pytest.mark.parametrize("value", [-1.0, float("inf")])
def test_a_bad_bias_radius_factor_is_a_config_error(value):
    with pytest.raises(ConfigError, match="edge_bias_radius_factor must be a finite number >= 0"):
        PipelineConfig(edge_bias_radius_factor=value)


# -- rendered scenes -------------------------------------------------------------------------


@pytest.fixture(scope="module")
def binned(sim_rig, robot):
    return Renderer(sim_rig, "clear", robot=robot, binning=2)


def _run(binned, robot, scene, seed: int, cfg: PipelineConfig | None = None):
    pair = binned.render(scene, seed)
    pipeline = Pipeline(binned.out_rig, cfg or PipelineConfig(), robot=robot)
    frame = StereoFrame(pair.left, pair.right, seed, q_arm=scene.q_arm)
    return pipeline.process(frame), pair.truth


def _shape(**changes) -> PipelineConfig:
    shape = dataclasses.replace(ShapeRoiConfig(), **changes)
    return PipelineConfig(detect2d=dataclasses.replace(Detect2DConfig(), shape=shape))


@pytest.mark.parametrize(("floor", "seed"), [("tiles", 8), ("ripples", 1005)])
def test_a_white_pipe_is_found_at_its_rim(binned, robot, floor, seed):
    """A white pipe's shaded limb: within 1 deg and 2 cm, the limbs' middles within 0.7 px.

    Without the rim test the lower limbs sit 1.5-2.5 px inside the pipe, on its shading, and
    the axis misses by 2.4-4.3 cm.
    """
    scene = make_scene(robot, seed, floor_kind=floor, pipe_colour="white", pipe_material="matte")
    det, truth = _run(binned, robot, scene, seed)
    assert found(det, truth.pipes[0]), det.reason or axis_errors(det, truth.pipes[0])
    pipe, cam = truth.pipes[0], binned.out_rig.left
    lines = det.stereo2d.left.lines
    assert det.stereo2d.left.diagnostics.roi_mode == "shape" and lines is not None
    for ln, true in zip((lines.upper, lines.lower), true_limb_lines(cam.K, pipe.axis_point,
                        pipe.axis_dir, pipe.radius), strict=True):  # fmt: skip
        off = [float(true @ np.append(e, 1.0)) for e in ln.endpoints]
        assert abs(np.mean(off)) < 0.7, off
    # the test can fail: the cause is the rim (at the known radius: the radius pool takes up
    # much of a width error common to the limbs, `tests/test_radius_pool.py`)
    off = dataclasses.replace(_shape(edge_rim=0.0), pool_radius=False)
    off_det, _ = _run(binned, robot, scene, seed, off)
    assert not found(off_det, truth.pipes[0])


def _retry_spy(monkeypatch) -> list:
    """The `rows` of every retry matched from now on (the finer pair's `_find` calls)."""
    calls: list = []
    real = ShapeRoiFinder._find

    def spy(self, left, right, rows=None, floor=None):
        if self.cfg.retry_width_px == 0 and self.cfg.width_px == ShapeRoiConfig().retry_width_px:
            calls.append(rows)
        return real(self, left, right, rows, floor)

    monkeypatch.setattr(ShapeRoiFinder, "_find", spy)
    return calls


def test_a_pipe_along_the_baseline_is_found_in_the_finer_pair(binned, robot, monkeypatch):
    """A black pipe nearly along the rows: the 256 px pair's matcher sees no height on it.

    The finer pair is matched only in the rows of the coarse pair's near-miss (its fragment).
    """
    scene = make_scene(
        robot, 1009, floor_kind="ripples", pipe_colour="black", pipe_material="matte"
    )
    calls = _retry_spy(monkeypatch)
    det, truth = _run(binned, robot, scene, 1009)
    assert found(det, truth.pipes[0]), det.reason
    assert len(calls) == 1 and calls[0] is not None
    first, end = calls[0]
    assert 0 < end - first < 0.6 * 287  # of the finer pair's 287 rows
    coarse, _ = _run(binned, robot, scene, 1009, _shape(retry_width_px=0))
    assert coarse.axis is None and "nothing long stands above the floor" in coarse.reason


def test_a_bare_floor_pays_no_retry(binned, robot, monkeypatch):
    """Tiles with nothing on them (bench pair 5000's kind): no near-miss, no finer pair."""
    scene = make_scene(robot, 5001, floor_kind="tiles", with_pipe=False)
    calls = _retry_spy(monkeypatch)
    det, _ = _run(binned, robot, scene, 5001, _shape())
    assert det.axis is None and "nothing long stands above the floor" in det.reason
    assert calls == []
    always, _ = _run(binned, robot, scene, 5001, _shape(retry_min_area_px=0))
    assert always.axis is None and calls == [(0, 287)]  # no gate: the whole finer pair


def test_a_vehicle_part_in_one_image_is_no_pipe(binned, robot):
    """A grey box cut by the left border: limbs in the right image only, not a pipe.

    (tools/bench_any_pipe.py's pipe-free pair 5038, a false detection before.)
    """
    scene = make_scene(robot, 5038, floor_kind="tiles", with_pipe=False, parts=2)
    det, _ = _run(binned, robot, scene, 5038)
    assert det.axis is None
    assert "this image only" in det.reason
