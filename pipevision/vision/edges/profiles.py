"""Edge profiles: short colour profiles across a line, sampled through the lens, and their edges.

A profile is a row of evenly spaced points in the UNDISTORTED pixel frame (K of the camera),
centre + (offset + k) * normal for k on a grid of `sample_step_px`. Its samples are read from
the raw (distorted) image: each row's first, middle and last points go through the lens model,
the others are interpolated by the quadratic through them (the distortion is smooth over a
profile; the error is ~1e-3 px), and one `cv2.remap` reads all rows of a pass at once
(bilinear). The colours are scaled by the grey-world gains; the gradient magnitude along the
profile is that of the 3-channel derivative after a [1, 2, 1] smoothing [grey level / px].

A *material edge* is one across which the chromaticity c / |c| changes by at least
`EdgeConfig.min_chroma`: a shadow's edge or a grout line only scales the floor's colour.
Edges are sub-pixel maxima (parabola through the peak and its neighbours) of the gradient.
The inner loops are numba kernels (`pipevision.vision.edges.kernels`).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import cv2
import numpy as np

from pipevision.camera import CameraModel
from pipevision.vision.edges import kernels as kern
from pipevision.vision.edges.types import EdgeConfig

_MODES = {"max": 0, "inner": 1, "outer": 2}
_NO_MASK = np.zeros((1, 1), bool)


@lru_cache(maxsize=8)
def undistortion_table(camera: CameraModel, scale: float) -> np.ndarray:
    """(h, w, 2) float32 undistorted full-resolution pixels of each pixel of a scaled image.

    `camera` is the full-resolution model; the table is for its images resized by `scale`.
    """
    rays = camera.scaled(scale).pixel_rays()
    K = camera.K
    uv = np.empty(rays.shape[:2] + (2,), np.float32)
    uv[..., 0] = K[0, 0] * rays[..., 0] + K[0, 2]
    uv[..., 1] = K[1, 1] * rays[..., 1] + K[1, 2]
    uv.setflags(write=False)
    return uv


def median(x: np.ndarray) -> float:
    """The median of an array's values (as np.median, without its overhead; no NaN check)."""
    v = np.asarray(x, dtype=float).ravel()
    n = len(v)
    if n == 0:
        return float("nan")
    k = n // 2
    if n % 2:
        return float(np.partition(v, k)[k])
    p = np.partition(v, (k - 1, k))
    return 0.5 * float(p[k - 1] + p[k])


def distort_px(camera: CameraModel, xu: np.ndarray) -> np.ndarray:
    """(..., 2) distorted pixels of (..., 2) undistorted pixels (K frame)."""
    shape = xu.shape
    xu = np.ascontiguousarray(xu, dtype=float).reshape(-1, 2)
    if camera.distortion_model != "equidistant":
        D = np.array(camera.D, float)  # a writable copy: one compiled signature
        return kern.distort_radtan(xu, camera.fx, camera.fy, camera.cx, camera.cy, D).reshape(shape)
    xy = np.column_stack([(xu[:, 0] - camera.cx) / camera.fx, (xu[:, 1] - camera.cy) / camera.fy])
    d = camera.distort(xy)
    out = np.column_stack([camera.fx * d[:, 0] + camera.cx, camera.fy * d[:, 1] + camera.cy])
    return out.reshape(shape)


@dataclass(frozen=True)
class SearchFrame:
    """An image of the pipe being searched: raw image, its camera, ROI and arm lookups."""

    bgr: np.ndarray  # (H, W, 3) uint8 raw full resolution
    gains: np.ndarray  # (3,) grey-world gains
    camera: CameraModel  # full resolution
    scale: float  # ROI resolution / full resolution
    roi: np.ndarray  # (h, w) bool ROI mask (all blobs)
    arm: np.ndarray | None  # (h, w) bool arm mask at ROI resolution
    arm_near: np.ndarray | None = None  # (h, w) bool the arm mask dilated by 2 ROI px
    # where `roi` is, when it covers only a box of the image (a tracked image's band box): (x,
    # y) of its first pixel and the image's (width, height) at ROI resolution; None: the whole
    # image (`roi_lookup` and the compiled searches' `mask_at` place it)
    roi_at: tuple[int, int, int, int] | None = None

    def roi_placement(self) -> np.ndarray:
        """(4,) int64 x, y of the ROI mask's first pixel, the image's width and height."""
        if self.roi_at is None:
            h, w = self.roi.shape
            return np.array([0, 0, w, h], np.int64)
        return np.array(self.roi_at, np.int64)

    def lookup(self, mask: np.ndarray, uv_d: np.ndarray) -> np.ndarray:
        """Mask at the ROI pixels nearest to full-resolution distorted pixels (..., 2)."""
        h, w = mask.shape
        return mask[self._pixels(uv_d, w, h)]

    def roi_lookup(self, uv_d: np.ndarray) -> np.ndarray:
        """`lookup` of the ROI where `roi_at` places it (False outside its box), as `mask_at`."""
        x0, y0, W, H = (int(x) for x in self.roi_placement())
        if (x0, y0) == (0, 0) and self.roi.shape == (H, W):
            return self.lookup(self.roi, uv_d)
        v, u = self._pixels(uv_d, W, H)
        h, w = self.roi.shape
        u, v = u - x0, v - y0
        inside = (u >= 0) & (u < w) & (v >= 0) & (v < h)
        out = np.zeros(u.shape, bool)
        out[inside] = self.roi[v[inside], u[inside]]
        return out

    def _pixels(self, uv_d: np.ndarray, w: int, h: int) -> tuple[np.ndarray, np.ndarray]:
        """(v, u) int indices of the ROI-resolution pixels nearest to `uv_d`, in a w x h image."""
        u = np.clip(np.rint((uv_d[..., 0] + 0.5) * self.scale - 0.5), 0, w - 1).astype(int)
        v = np.clip(np.rint((uv_d[..., 1] + 0.5) * self.scale - 0.5), 0, h - 1).astype(int)
        return v, u


def gradient_profiles(
    frame: SearchFrame,
    centres: np.ndarray,
    normal: np.ndarray,
    window: tuple[float, float],
    step: float,
    offsets: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Colour-gradient magnitude on profiles through `centres` (N, 2) along `normal` (2,).

    Profile i covers centres[i] + (offsets[i] + k) * normal for k in `window` = (k_out, k_in)
    [px], two extra samples each end. Returns k (G,), g (N, G) float32 [grey / px], a (N,)
    flag (the profile is inside the image and clear of the arm mask) and the gained colours
    (N, G + 4, 3) float32.
    """
    k = np.arange(window[0] - 2 * step, window[1] + 2 * step + 1e-9, step)
    K = len(k)
    shift = np.zeros(len(centres)) if offsets is None else offsets

    def at(kk: float) -> np.ndarray:
        return centres + (shift + kk)[:, None] * normal

    # the first, the middle (mean of the two central samples) and the last sample of each row
    ends = np.stack([at(k[0]), 0.5 * (at(k[(K - 1) // 2]) + at(k[K // 2])), at(k[-1])], axis=1)
    H, W = frame.bgr.shape[:2]
    uv, valid = kern.profile_map(distort_px(frame.camera, ends), K, W, H)
    if frame.arm is not None and len(centres):
        valid &= ~kern.rows_touching(frame.arm, uv, frame.scale)
    raw = cv2.remap(frame.bgr, uv, None, cv2.INTER_LINEAR)
    if raw.ndim == 2:  # a single profile comes back as (K, 3)
        raw = raw.reshape(len(centres), K, 3)
    vals, g = kern.colour_gradients(np.ascontiguousarray(raw), frame.gains.astype(np.float32), step)
    return k[2:-2], g, valid, vals


def material_edges(vals: np.ndarray, step: float, min_chroma: float) -> np.ndarray:
    """(N, G) bool: where the colour changes in kind, not only in brightness.

    Across a shadow's edge or a grout line the floor's colour is scaled (the same
    chromaticity, c / |c|); across the pipe's outline it changes. `vals` (N, G + 4, 3) are
    profile colours as `gradient_profiles` returns them; the means over 1.5-3.5 px either
    side of each gradient sample are compared.
    """
    return kern.material_mask(np.ascontiguousarray(vals), float(step), float(min_chroma))


def pick_peaks(
    k: np.ndarray,
    g: np.ndarray,
    mode: str,
    strong: float,
    nms: int,
    noise: float = 0.0,
    allowed: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Sub-pixel edge position (N,) [px], strength (N,) and validity (N,) on each row of g.

    A peak is a local maximum of g that is the largest within `nms` samples either side.
    Among the peaks at least `strong` times the row's largest and `noise` times its median,
    mode "inner" takes the one of largest k, "outer" the one of smallest k; "max" takes the
    largest peak. `allowed` (N, G) bool restricts the candidates of "inner" and "outer".
    """
    mask = _NO_MASK if allowed is None else allowed
    return kern.pick_peaks(
        k, np.ascontiguousarray(g), _MODES[mode], float(strong), int(nms), float(noise), mask,
        allowed is not None,
    )  # fmt: skip


def profile_edges(
    frame: SearchFrame,
    centres: np.ndarray,
    normal: np.ndarray,
    window: tuple[float, float],
    cfg: EdgeConfig,
    offsets: np.ndarray | None = None,
    smooth_stations: bool = False,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The strongest material edge on each profile (see `gradient_profiles`).

    With `smooth_stations`, each profile's gradient is averaged [1, 2, 1] with its valid
    neighbours' (profiles aligned on a line). Returns edge points (N, 2), strengths (N,) and
    validity (N,).
    """
    step = cfg.sample_step_px
    k, g, valid, vals = gradient_profiles(frame, centres, normal, window, step, offsets)
    g = np.where(material_edges(vals, step, cfg.min_chroma), g, np.float32(0.0))
    if smooth_stations and len(g) >= 3:
        g = kern.smooth_across(g, valid)
    t, strength, ok = pick_peaks(k, g, "max", strong=1.0, nms=2)
    shift = np.zeros(len(centres)) if offsets is None else offsets
    pts = centres + (t + shift)[:, None] * normal
    return pts, strength, valid & ok


def warm_up() -> None:
    """Load (or compile) every kernel for the argument types the edge stage passes.

    numba compiles on first call; with `cache=True` that is a load from `__pycache__`
    (~0.2 s for all kernels), but it would otherwise fall on the first image's edge stage.
    `pipevision.vision.image.detect2d.PipeDetector2D` calls this once on construction.
    """
    cam = CameraModel(8, 8, np.array([[8.0, 0, 4], [0, 8.0, 4], [0, 0, 1]]), np.zeros(5))
    roi = np.zeros((4, 4), bool)
    roi[1:3] = True
    frame = SearchFrame(np.full((8, 8, 3), 128, np.uint8), np.ones(3), cam, 0.5, roi, ~roi)
    centres = np.array([[3.0, 2.0 + i] for i in range(4)])
    normal = np.array([0.0, 1.0])
    cfg = EdgeConfig()
    k, g, valid, vals = gradient_profiles(frame, centres, normal, (-1.0, 1.0), 0.5)
    allowed = material_edges(vals, 0.5, cfg.min_chroma)
    pick_peaks(k, g, "inner", 0.5, 2, 1.5, allowed)
    pick_peaks(k, g.mean(axis=0, keepdims=True), "outer", 0.3, 4, 1.5, allowed[:1])
    profile_edges(frame, centres, normal, (-1.0, 1.0), cfg, np.zeros(4), True)
    profile_edges(frame, centres, normal, (-1.0, 1.0), cfg, np.zeros(4), False)
    kern.tukey_line(centres, 1.5, np.array([1.0, 0.0, -3.0]), True, 1)
    kern.tukey_quadratic(centres[:, 1].copy(), centres[:, 0].copy(), 1.5)
    lut = np.zeros((4, 4, 2), np.float32)
    lut.setflags(write=False)  # as `undistortion_table`'s
    kern.mask_points(roi, lut, 6000)  # `limbs.roi_points` of the detection
