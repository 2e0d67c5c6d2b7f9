"""HSV region of interest: hue scales, the band, blobs, ranking and the arm mask."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from pipevision.errors import ConfigError
from pipevision.vision.image.roi import RoiConfig, RoiResult, band_mask, find_roi, hue_to_full


def _bgr_of_hue(deg: float, s: float = 0.8, v: float = 0.8) -> np.ndarray:
    hsv = np.array([[[deg / 2.0, s * 255, v * 255]]], np.uint8)  # OpenCV HSV: hue deg / 2
    return cv2.cvtColor(hsv, cv2.COLOR_HSV2BGR)


def test_hue_scales():
    assert hue_to_full(180.0, "deg") == pytest.approx(128.0)
    assert hue_to_full(90.0, "half") == pytest.approx(128.0)
    assert hue_to_full(22.0, "full") == 22.0
    lo, hi = RoiConfig.maris().hue_min, RoiConfig.maris().hue_max
    # MARIS' yellow band is about 31-49 deg
    assert lo * 360 / 256 == pytest.approx(30.9, abs=0.1)
    assert hi * 360 / 256 == pytest.approx(49.2, abs=0.1)
    with pytest.raises(ConfigError, match="hue scale"):
        hue_to_full(10.0, "radians")


def test_band_contains_yellow_not_blue_on_every_scale():
    for cfg in (
        RoiConfig.maris(),
        RoiConfig(hue_scale="deg", hue_min=31.0, hue_max=49.0, sat_min=63),
        RoiConfig(hue_scale="half", hue_min=15.5, hue_max=24.5, sat_min=63),
    ):
        assert band_mask(_bgr_of_hue(40.0), cfg)[0, 0] == 255
        assert band_mask(_bgr_of_hue(190.0), cfg)[0, 0] == 0  # pool cyan
        assert band_mask(_bgr_of_hue(40.0, s=0.1), cfg)[0, 0] == 0  # washed out
    # the MARIS numbers read on the 0-179 scale are a different (orange-green) band
    wrong = RoiConfig(hue_scale="half", hue_min=22.0, hue_max=35.0, sat_min=63)
    assert band_mask(_bgr_of_hue(40.0), wrong)[0, 0] == 0


def test_band_across_red_wraps():
    cfg = RoiConfig(hue_scale="deg", hue_min=340.0, hue_max=20.0)
    assert band_mask(_bgr_of_hue(350.0), cfg)[0, 0] == 255
    assert band_mask(_bgr_of_hue(10.0), cfg)[0, 0] == 255
    assert band_mask(_bgr_of_hue(180.0), cfg)[0, 0] == 0


def _scene(seed=0):
    """Cyan floor with noise, a long yellow bar, a short yellow bar and yellow speckle."""
    rng = np.random.default_rng(seed)
    img = np.empty((240, 320, 3), np.uint8)
    img[:] = _bgr_of_hue(190.0, 0.3, 0.7)
    yellow = _bgr_of_hue(42.0)[0, 0].tolist()
    cv2.line(img, (30, 60), (280, 150), yellow, 14)
    cv2.line(img, (40, 200), (110, 215), yellow, 10)
    for _ in range(30):
        u, v = rng.integers(0, 320), rng.integers(0, 240)
        img[v, u] = yellow
    noise = rng.normal(0, 3, img.shape)
    return np.clip(img + noise, 0, 255).astype(np.uint8)


def test_blobs_are_ranked_and_speckle_dropped():
    res = find_roi(_scene())
    assert res.found and res.reason is None
    assert len(res.blobs) == 2
    big, small = res.blobs
    assert big.support_px > small.support_px
    assert big.elongation > 5.0
    assert cv2.pointPolygonTest(big.hull.reshape(-1, 1, 2), (155.0, 105.0), False) > 0
    assert res.mask[105, 155] and not res.mask[20, 300]


def test_without_shape_stats_the_same_blobs_and_mask():
    full, lean = find_roi(_scene()), find_roi(_scene(), shape_stats=False)
    assert np.array_equal(full.mask, lean.mask) and np.array_equal(full.band, lean.band)
    assert [b.support_px for b in full.blobs] == [b.support_px for b in lean.blobs]
    for a, b in zip(full.blobs, lean.blobs, strict=True):
        assert np.array_equal(a.hull, b.hull) and np.isnan(b.elongation)
        assert np.isnan(b.centroid).all() and np.isfinite(a.centroid).all()
    # the scatter's eigenvalues in closed form: those of numpy's covariance of the pixels
    big = full.blobs[0]
    inside = np.zeros(full.band.shape, np.uint8)
    cv2.fillConvexPoly(inside, big.hull, 1)
    vs, us = np.nonzero(inside.astype(bool) & full.band)
    ev = np.linalg.eigvalsh(np.cov(np.vstack([us, vs]).astype(float)))
    assert big.elongation == pytest.approx(np.sqrt(ev[1] / ev[0]), rel=1e-9)
    assert big.centroid == pytest.approx([us.mean(), vs.mean()], rel=1e-12)


def test_a_box_roi_placed_in_its_image():
    res = find_roi(_scene()[40:200, 60:300])
    placed = RoiResult(res.band, res.mask, res.blobs, res.reason, (60, 40))
    whole = placed.whole_mask((240, 320))
    assert whole.shape == (240, 320) and whole.sum() == res.mask.sum()
    assert np.array_equal(whole[40:200, 60:300], res.mask)
    assert res.whole_mask(res.mask.shape) is res.mask


def test_arm_mask_removes_pixels_and_splits_the_pipe():
    arm = np.zeros((240, 320), bool)
    arm[:, 140:170] = True
    res = find_roi(_scene(), arm_mask=arm)
    assert not res.mask[arm].any() and not res.band[arm].any()
    assert len(res.blobs) == 3  # the long bar is cut in two


def test_no_yellow_says_why():
    img = np.full((120, 160, 3), 128, np.uint8)
    res = find_roi(img)
    assert not res.found and "no ROI" in res.reason
    img[50:52, 10:12] = _bgr_of_hue(42.0)[0, 0]
    res = find_roi(img, RoiConfig(min_area_px=50))
    assert not res.found and "no ROI" in res.reason


def test_config_errors():
    with pytest.raises(ConfigError, match=r"outside \[0, 256\]"):
        RoiConfig(hue_max=300.0)
    with pytest.raises(ConfigError, match="hue_scale"):
        RoiConfig(hue_scale="rad")
