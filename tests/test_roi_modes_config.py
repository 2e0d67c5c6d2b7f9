"""Settings of the ROI modes and of wrapping hue bands: written to YAML and read back exactly."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from pipevision.errors import ConfigError
from pipevision.vision.config_file import dump_pipeline_config, load_pipeline_config
from pipevision.vision.image.detect2d import Detect2DConfig
from pipevision.vision.image.roi import RoiConfig, band_mask
from pipevision.vision.image.shape_roi import ShapeRoiConfig
from pipevision.vision.pipeline import PipelineConfig


def _with(roi: RoiConfig, shape: ShapeRoiConfig | None = None) -> PipelineConfig:
    d2 = Detect2DConfig(roi=roi, shape=shape or ShapeRoiConfig())
    return PipelineConfig(detect2d=d2)


def test_the_default_roi_mode_is_auto():
    assert PipelineConfig().detect2d.roi.mode == "auto"


@pytest.mark.parametrize("mode", ["colour", "shape", "auto"])
def test_roi_mode_round_trips(tmp_path, mode):
    cfg = _with(RoiConfig(mode=mode), ShapeRoiConfig(width_px=200, min_height_m=0.04))
    path = tmp_path / "settings.yaml"
    path.write_text(dump_pipeline_config(cfg))
    back = load_pipeline_config(path)
    assert back == cfg and back.detect2d.roi.mode == mode
    assert back.detect2d.shape.width_px == 200


def test_an_unknown_roi_mode_names_the_modes(tmp_path):
    path = tmp_path / "settings.yaml"
    path.write_text("detect2d:\n  roi: {mode: hue}\n")
    with pytest.raises(ConfigError, match="colour.*shape.*auto"):
        load_pipeline_config(path)


def test_a_red_band_across_hue_0_round_trips_and_still_wraps(tmp_path):
    """Red on the full scale, 240-10: written, read back, and the read band takes red only."""
    cfg = _with(RoiConfig(hue_scale="full", hue_min=240.0, hue_max=10.0, sat_min=60))
    path = tmp_path / "red.yaml"
    path.write_text(dump_pipeline_config(cfg))
    assert "hue_min: 240.0" in path.read_text() and "hue_max: 10.0" in path.read_text()
    back = load_pipeline_config(path)
    assert back == cfg
    roi = back.detect2d.roi
    assert roi.hue_min > roi.hue_max
    # pure red (hue 0), a red just below 360 deg (hue ~250 full) and green, blue, yellow
    bgr = np.array([[[0, 0, 200], [40, 0, 200], [0, 200, 0], [200, 0, 0], [0, 200, 200]]], np.uint8)
    inside = band_mask(bgr, roi)[0] > 0
    assert inside.tolist() == [True, True, False, False, False]


def test_a_hand_written_wrapping_band_on_the_degree_scale_loads(tmp_path):
    path = tmp_path / "red.yaml"
    path.write_text("detect2d:\n  roi: {hue_scale: deg, hue_min: 340, hue_max: 15, mode: colour}\n")
    roi = load_pipeline_config(path).detect2d.roi
    assert (roi.hue_scale, roi.hue_min, roi.hue_max, roi.mode) == ("deg", 340.0, 15.0, "colour")
    again = tmp_path / "again.yaml"
    again.write_text(dump_pipeline_config(load_pipeline_config(path)))
    assert load_pipeline_config(again).detect2d.roi == roi


def test_shape_settings_are_checked():
    with pytest.raises(ConfigError):
        ShapeRoiConfig(block_px=4)
    with pytest.raises(ConfigError):
        ShapeRoiConfig(min_height_m=0.5, max_height_m=0.3)
    with pytest.raises(ConfigError):
        dataclasses.replace(ShapeRoiConfig(), matcher="census")


def test_the_learned_hue_arc_wraps_through_red():
    from pipevision.vision.image.roi_modes import hue_arc

    rng = np.random.default_rng(0)
    red = np.concatenate([rng.integers(245, 256, 500), rng.integers(0, 8, 500)])
    lo, hi = hue_arc(red, 0.95)
    assert lo > hi and lo >= 240 and hi <= 10
    green = rng.integers(80, 100, 1000)
    lo, hi = hue_arc(green, 0.95)
    assert 80 <= lo < hi <= 100
