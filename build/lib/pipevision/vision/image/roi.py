"""Colour region of interest: pixels in a yellow HSV band, smoothed, as ranked convex blobs.

MARIS thresholded the grey-world restored image in HSV, blurred the binary mask with a wide
Gaussian and thresholded it again (a soft majority vote that fills holes and drops speckle),
then took the convex hulls of the outer contours and dropped the small ones. This module does
the same at the (reduced) resolution it is given, removes the arm's pixels first, and ranks the
blobs by how many in-band pixels they hold.

Hue scales (say which one a number is on, `RoiConfig.hue_scale`):

- ``"full"``: OpenCV's COLOR_BGR2HSV_FULL, hue 0-255 for 0-360 deg. MARIS' yellow band
  "hue 22-35" is on this scale (31-49 deg).
- ``"half"``: OpenCV's COLOR_BGR2HSV, hue 0-179 for 0-358 deg (deg / 2).
- ``"deg"``: degrees, 0-360.

Saturation and value are 0-255 on every scale.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from pipevision.errors import ConfigError, ImageError

#: Hue units per 360 deg on each scale.
HUE_SCALES = {"full": 256.0, "half": 180.0, "deg": 360.0}


def hue_to_full(hue: float, scale: str) -> float:
    """A hue on `scale` expressed on OpenCV's HSV_FULL scale (0-255 for 0-360 deg)."""
    if scale not in HUE_SCALES:
        raise ConfigError(f"hue scale {scale!r} unknown; expected one of {tuple(HUE_SCALES)}")
    return hue * 256.0 / HUE_SCALES[scale]


@dataclass(frozen=True)
class RoiConfig:
    """The yellow band and the mask clean-up, in pixels of the image the ROI is computed on."""

    hue_scale: str = "full"  # scale of hue_min / hue_max: "full" (0-255), "half" (0-179), "deg"
    hue_min: float = 12.0  # lower hue bound (17 deg); MARIS: 22 on "full"
    hue_max: float = 48.0  # upper hue bound (68 deg); MARIS: 35 on "full"
    sat_min: int = 30  # minimum saturation (0-255); MARIS: 63 (too high for turbid water)
    val_min: int = 30  # minimum value (0-255); MARIS: 30
    blur_sigma_px: float = 2.0  # Gaussian sigma of the soft majority vote on the binary mask
    vote_threshold: float = 0.5  # keep pixels whose blurred mask is above this fraction
    close_px: int = 5  # closing kernel (fills small gaps along the pipe); 0: none
    min_area_px: float = 120.0  # drop blobs whose hull is smaller than this [px^2]
    min_support: float = 0.4  # drop blobs whose in-band pixels fill less of the hull than this
    max_blobs: int = 3  # keep at most this many candidates, best first

    def __post_init__(self) -> None:
        if self.hue_scale not in HUE_SCALES:
            raise ConfigError(
                f"hue_scale {self.hue_scale!r} unknown; expected one of {tuple(HUE_SCALES)}"
            )
        top = HUE_SCALES[self.hue_scale]
        for name in ("hue_min", "hue_max"):
            v = getattr(self, name)
            if not 0.0 <= v <= top:
                raise ConfigError(
                    f"{name} = {v} is outside [0, {top:g}] of the {self.hue_scale!r} hue scale"
                )
        if not 0.0 < self.vote_threshold < 1.0:
            raise ConfigError(f"vote_threshold must be in (0, 1), got {self.vote_threshold}")

    @classmethod
    def maris(cls) -> RoiConfig:
        """The MARIS band: hue 22-35 on HSV_FULL, saturation >= 63, value >= 30."""
        return cls(hue_scale="full", hue_min=22.0, hue_max=35.0, sat_min=63, val_min=30)


@dataclass(frozen=True)
class RoiBlob:
    """One candidate pipe region, in pixels of the ROI image."""

    hull: np.ndarray  # (N, 2) int32 convex hull vertices (u, v) [px]
    area_px: float  # hull area [px^2]
    support_px: int  # in-band pixels inside the hull
    centroid: np.ndarray  # (2,) (u, v) of the in-band pixels [px]
    elongation: float  # sqrt of the ratio of the pixel scatter's eigenvalues (>= 1)
    touches_border: bool  # the hull reaches the image border


@dataclass(frozen=True)
class RoiResult:
    """The ROI of one image: the in-band pixels, the kept blobs and why none may be kept."""

    band: np.ndarray  # (h, w) bool raw in-band pixels (arm removed)
    mask: np.ndarray  # (h, w) bool union of the kept blobs' filled hulls, arm removed
    blobs: tuple[RoiBlob, ...]  # best first (hulls in pixels of the whole image)
    reason: str | None  # None when a blob was kept, else why not
    # (x, y) of the masks' first pixel in the image: (0, 0) when they cover all of it; a
    # tracked image's ROI is that of its band box only, placed here (nothing else computed)
    origin: tuple[int, int] = (0, 0)
    # (width, height) of the image the masks belong to when they cover only its box (tracked)
    image_size: tuple[int, int] | None = None

    @property
    def found(self) -> bool:
        """True when at least one blob was kept."""
        return bool(self.blobs)

    def whole_mask(self, shape: tuple[int, int] | None = None) -> np.ndarray:
        """(H, W) bool `mask` in an image of `shape` (False outside the masks' box).

        `shape` defaults to that of `image_size` (a tracked image's box), else the mask's own.
        """
        if shape is None:
            shape = self.mask.shape if self.image_size is None else self.image_size[::-1]
        if self.origin == (0, 0) and self.mask.shape == tuple(shape):
            return self.mask
        out = np.zeros(shape, bool)
        x0, y0 = self.origin
        h, w = self.mask.shape
        out[y0 : y0 + h, x0 : x0 + w] = self.mask
        return out


def band_mask(bgr: np.ndarray, cfg: RoiConfig) -> np.ndarray:
    """(H, W) uint8 (0 / 255) of the pixels in the config's HSV band (HSV_FULL internally)."""
    bgr = np.asarray(bgr)
    if bgr.ndim != 3 or bgr.shape[2] != 3 or bgr.dtype != np.uint8:
        raise ImageError(f"expected an (H, W, 3) uint8 BGR image, got {bgr.shape} {bgr.dtype}")
    hsv = cv2.cvtColor(bgr, cv2.COLOR_BGR2HSV_FULL)
    h0 = hue_to_full(cfg.hue_min, cfg.hue_scale)
    h1 = hue_to_full(cfg.hue_max, cfg.hue_scale)
    lo_s, lo_v = int(cfg.sat_min), int(cfg.val_min)
    if h0 <= h1:
        lo = np.array([int(np.ceil(h0)), lo_s, lo_v], np.uint8)
        hi = np.array([min(int(np.floor(h1)), 255), 255, 255], np.uint8)
        return cv2.inRange(hsv, lo, hi)
    # a band across red (hue 0): two ranges
    top = np.full(3, 255, np.uint8)
    a = cv2.inRange(hsv, np.array([min(int(np.ceil(h0)), 255), lo_s, lo_v], np.uint8), top)
    b = cv2.inRange(
        hsv, np.array([0, lo_s, lo_v], np.uint8), np.array([int(h1), 255, 255], np.uint8)
    )
    return cv2.bitwise_or(a, b)


def find_roi(
    bgr: np.ndarray,
    cfg: RoiConfig | None = None,
    arm_mask: np.ndarray | None = None,
    shape_stats: bool = True,
) -> RoiResult:
    """Candidate pipe blobs in a (grey-world restored) BGR image.

    Args:
        bgr: (h, w, 3) uint8 image, usually at half resolution.
        cfg: band and clean-up settings; defaults to `RoiConfig()`.
        arm_mask: optional (h, w) bool, True on the arm (removed before anything else).
        shape_stats: False: the blobs' centroid and elongation are not computed (nan); the
            tracking mode needs only the mask (the blobs kept are the same).

    Returns:
        The `RoiResult`; `reason` says why no blob was kept.
    """
    cfg = cfg or RoiConfig()
    band = band_mask(bgr, cfg)
    h, w = band.shape
    if arm_mask is not None:
        arm = np.asarray(arm_mask, dtype=bool)
        if arm.shape != (h, w):
            raise ImageError(f"arm mask shape {arm.shape} does not match the image {(h, w)}")
        band[arm] = 0
    empty = np.zeros((h, w), bool)
    n_band = int(cv2.countNonZero(band))
    if n_band < cfg.min_area_px * cfg.min_support:
        return RoiResult(band > 0, empty, (), f"no ROI: {n_band} px in the HSV band")
    # The vote, the closing and the contours only see the band's bounding box plus a margin
    # wider than the blur and closing kernels: outside it the band is empty, so the result is
    # the same as over the whole image (the crop reaches the image border where that is near).
    bx, by, bw, bh = cv2.boundingRect(band)
    m = int(np.ceil(4.0 * max(cfg.blur_sigma_px, 0.0))) + max(cfg.close_px, 0) + 2
    x0, y0 = max(bx - m, 0), max(by - m, 0)
    x1, y1 = min(bx + bw + m, w), min(by + bh + m, h)
    vote = band[y0:y1, x0:x1]
    if cfg.blur_sigma_px > 0:
        vote = cv2.GaussianBlur(vote, (0, 0), cfg.blur_sigma_px)
        vote = cv2.threshold(vote, 255 * cfg.vote_threshold, 255, cv2.THRESH_BINARY)[1]
    if cfg.close_px > 1:
        k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (cfg.close_px, cfg.close_px))
        vote = cv2.morphologyEx(vote, cv2.MORPH_CLOSE, k)
    contours, _ = cv2.findContours(
        np.ascontiguousarray(vote), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE, offset=(x0, y0)
    )
    blobs = []
    n_small = n_sparse = 0
    for c in contours:
        hull = cv2.convexHull(c).reshape(-1, 2)
        area = float(cv2.contourArea(hull))
        if area < cfg.min_area_px:
            n_small += 1
            continue
        blob = _describe(hull, area, band, (h, w), shape_stats)
        if blob is None or blob.support_px < cfg.min_support * area:
            n_sparse += 1
            continue
        blobs.append(blob)
    if not blobs:
        reason = (
            f"no ROI: {len(contours)} regions, {n_small} smaller than {cfg.min_area_px:g} px^2, "
            f"{n_sparse} with in-band support below {cfg.min_support:g}"
        )
        return RoiResult(band > 0, empty, (), reason)
    blobs.sort(key=lambda b: -b.support_px)
    kept = tuple(blobs[: cfg.max_blobs])
    mask_u8 = np.zeros((h, w), np.uint8)
    for b in kept:
        cv2.fillConvexPoly(mask_u8, b.hull, 255)
    mask = mask_u8 > 0
    if arm_mask is not None:
        mask &= ~np.asarray(arm_mask, dtype=bool)
    return RoiResult(band > 0, mask, kept, None)


def _describe(
    hull: np.ndarray, area: float, band: np.ndarray, shape: tuple[int, int], stats: bool = True
) -> RoiBlob | None:
    """Support, centroid and elongation (nan without `stats`) of the in-band pixels in a hull."""
    h, w = shape
    x0, y0 = hull.min(axis=0)
    x1, y1 = hull.max(axis=0) + 1
    sub = np.zeros((y1 - y0, x1 - x0), np.uint8)
    cv2.fillConvexPoly(sub, hull - [x0, y0], 1)
    inside = cv2.bitwise_and(sub, band[y0:y1, x0:x1])
    touches = bool(x0 <= 0 or y0 <= 0 or x1 >= w or y1 >= h)
    if not stats:
        n = int(cv2.countNonZero(inside))
        if n < 3:
            return None
        nan = float("nan")
        return RoiBlob(hull.astype(np.int32), area, n, np.array([nan, nan]), nan, touches)
    mom = cv2.moments(inside, binaryImage=True)
    n = int(round(mom["m00"]))
    if n < 3:
        return None
    centroid = np.array([mom["m10"] / mom["m00"] + x0, mom["m01"] / mom["m00"] + y0])
    # the eigenvalues of the pixels' scatter (np.cov normalisation) from the central moments
    a, b, c = mom["mu20"] / (n - 1), mom["mu11"] / (n - 1), mom["mu02"] / (n - 1)
    mean, dev = 0.5 * (a + c), float(np.hypot(0.5 * (a - c), b))
    elong = float(np.sqrt((mean + dev) / max(mean - dev, 1e-9)))
    return RoiBlob(hull.astype(np.int32), area, n, centroid, elong, touches)
