"""Grey-world colour restoration: per-channel gains that make the scene's average grey.

The grey-world hypothesis (MARIS ref [40]) assumes the average surface reflectance of a scene is
achromatic, so under water, where red is absorbed first, scaling each channel by the ratio of a
reference level to its own mean restores the hue of a yellow pipe. Two variants:

- ``"maris"`` (the MARIS code, the default): gain_c = max(channel means) / mean_c. The
  brightest channel is left alone, the others are raised to its level.
- ``"mean"`` (the textbook variant): gain_c = mean(channel means) / mean_c. The overall
  brightness is kept.

The gains are a diagonal colour map, so a stage that only needs a few pixels (the edge
profiles) applies them to those pixels instead of to the whole image.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from pipevision.errors import ConfigError, ImageError

GREY_WORLD_METHODS = ("maris", "mean")


@dataclass(frozen=True)
class GreyWorldConfig:
    """Settings of the grey-world restoration."""

    method: str = "maris"  # "maris": max(means) / mean_c; "mean": mean(means) / mean_c
    stride_px: int = 4  # channel means over every stride-th row and column (speed)
    max_gain: float = 8.0  # clip the gains to [1 / max_gain, max_gain] (black or flat images)

    def __post_init__(self) -> None:
        if self.method not in GREY_WORLD_METHODS:
            raise ConfigError(
                f"grey-world method {self.method!r} unknown; expected one of {GREY_WORLD_METHODS}"
            )
        if self.stride_px < 1:
            raise ConfigError(f"stride_px must be >= 1, got {self.stride_px}")
        if not self.max_gain >= 1.0:
            raise ConfigError(f"max_gain must be >= 1, got {self.max_gain}")


def _check_bgr(bgr: np.ndarray) -> np.ndarray:
    bgr = np.asarray(bgr)
    if bgr.ndim != 3 or bgr.shape[2] != 3:
        raise ImageError(f"expected an (H, W, 3) BGR image, got shape {bgr.shape}")
    return bgr


def grey_world_gains(
    bgr: np.ndarray, cfg: GreyWorldConfig | None = None, mask: np.ndarray | None = None
) -> np.ndarray:
    """(3,) per-channel gains (B, G, R order) that make the image's mean colour grey.

    Args:
        bgr: (H, W, 3) image, any numeric dtype, OpenCV channel order.
        cfg: the variant and sampling; defaults to `GreyWorldConfig()`.
        mask: optional (H, W) bool, True where pixels count (e.g. not the arm).

    Returns:
        (3,) float gains; an all-black image gives (1, 1, 1).
    """
    cfg = cfg or GreyWorldConfig()
    bgr = _check_bgr(bgr)
    s = cfg.stride_px
    sub = bgr[::s, ::s]
    if mask is not None:
        m = np.asarray(mask, dtype=bool)
        if m.shape != bgr.shape[:2]:
            raise ImageError(f"mask shape {m.shape} does not match image {bgr.shape[:2]}")
        means = np.array(cv2.mean(np.ascontiguousarray(sub), m[::s, ::s].astype(np.uint8))[:3])
    else:
        means = np.array(cv2.mean(np.ascontiguousarray(sub))[:3])
    if not np.all(means > 0):
        return np.ones(3)
    ref = means.max() if cfg.method == "maris" else means.mean()
    return np.clip(ref / means, 1.0 / cfg.max_gain, cfg.max_gain)


def apply_gains(bgr: np.ndarray, gains: np.ndarray) -> np.ndarray:
    """(H, W, 3) uint8 image with each channel multiplied by its gain, saturated at 255."""
    bgr = _check_bgr(bgr)
    g = np.asarray(gains, dtype=float).reshape(3)
    return cv2.transform(bgr.astype(np.uint8, copy=False), np.diag(g))


def grey_world(
    bgr: np.ndarray, cfg: GreyWorldConfig | None = None, mask: np.ndarray | None = None
) -> np.ndarray:
    """Grey-world restored copy of a uint8 BGR image (see the module docstring)."""
    return apply_gains(bgr, grey_world_gains(bgr, cfg, mask))
