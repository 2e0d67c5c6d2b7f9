"""Grey-world colour restoration: both variants, masks and errors."""

from __future__ import annotations

import numpy as np
import pytest

from pipevision.errors import ConfigError, ImageError
from pipevision.vision.image.color import GreyWorldConfig, apply_gains, grey_world, grey_world_gains


def _water_image(seed=0, shape=(96, 128)):
    """A random scene whose colour is cast blue-green: red attenuated, as under water."""
    rng = np.random.default_rng(seed)
    grey = rng.uniform(40, 200, shape)
    cast = np.array([1.0, 0.8, 0.35])  # B, G, R
    return np.clip(grey[..., None] * cast + rng.normal(0, 2, shape + (3,)), 0, 255).astype(np.uint8)


def test_maris_gains_lift_channels_to_the_largest_mean():
    img = _water_image()
    g = grey_world_gains(img, GreyWorldConfig(stride_px=1))
    means = img.reshape(-1, 3).mean(axis=0)
    np.testing.assert_allclose(g, means.max() / means, rtol=1e-9)
    assert g.min() == pytest.approx(1.0)  # the brightest channel is left alone
    np.testing.assert_allclose(g * means, means.max(), rtol=1e-9)


def test_mean_variant_keeps_the_overall_brightness():
    img = _water_image(1)
    g = grey_world_gains(img, GreyWorldConfig(method="mean", stride_px=1))
    means = img.reshape(-1, 3).mean(axis=0)
    np.testing.assert_allclose(g * means, means.mean(), rtol=1e-9)


def test_restored_image_is_grey_on_average():
    img = _water_image(2)
    out = grey_world(img, GreyWorldConfig(method="mean", stride_px=1))
    m = out.reshape(-1, 3).mean(axis=0)
    assert np.ptp(m) < 0.01 * m.mean() + 1.0
    assert out.dtype == np.uint8 and out.shape == img.shape


def test_stride_estimates_the_same_gains():
    img = _water_image(3, (400, 500))
    g1 = grey_world_gains(img, GreyWorldConfig(stride_px=1))
    g4 = grey_world_gains(img, GreyWorldConfig(stride_px=4))
    np.testing.assert_allclose(g1, g4, rtol=0.01)


def test_mask_excludes_pixels_from_the_means():
    img = _water_image(4)
    img[:, :64] = (200, 200, 200)  # a grey arm over the left half
    mask = np.zeros(img.shape[:2], bool)
    mask[:, 64:] = True
    g_masked = grey_world_gains(img, GreyWorldConfig(stride_px=1), mask)
    g_right = grey_world_gains(img[:, 64:], GreyWorldConfig(stride_px=1))
    np.testing.assert_allclose(g_masked, g_right, rtol=1e-6)


def test_apply_gains_saturates():
    img = np.full((2, 2, 3), 200, np.uint8)
    out = apply_gains(img, [1.0, 1.0, 2.0])
    assert out[0, 0, 2] == 255 and out[0, 0, 0] == 200


def test_black_image_gives_unit_gains():
    np.testing.assert_array_equal(grey_world_gains(np.zeros((8, 8, 3), np.uint8)), 1.0)


def test_errors():
    with pytest.raises(ConfigError, match="unknown"):
        GreyWorldConfig(method="white_patch")
    with pytest.raises(ImageError, match=r"\(H, W, 3\)"):
        grey_world_gains(np.zeros((8, 8), np.uint8))
    with pytest.raises(ImageError, match="mask shape"):
        grey_world_gains(np.zeros((8, 8, 3), np.uint8), mask=np.ones((4, 4), bool))
