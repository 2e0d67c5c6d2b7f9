"""Edge profiles: the image searched, its lens, and short colour profiles across a line.

A profile is a row of evenly spaced points in the UNDISTORTED pixel frame (K of the camera),
centre + (offset + k) * normal for k on a grid of `sample_step_px`. Its samples are read from
the raw (distorted) image: each row's first, middle and last points go through the lens model,
the others are interpolated by the quadratic through them (the distortion is smooth over a
profile; the error is ~1e-3 px), and read bilinearly (as `cv2.remap`). The colours are
scaled by the grey-world gains; the gradient magnitude along the profile is that of the
3-channel derivative after a [1, 2, 1] smoothing [grey level / px].

A *material edge* is one across which the chromaticity c / |c| changes by at least
`EdgeConfig.min_chroma`: a shadow's edge or a grout line only scales the floor's colour.
Edges are sub-pixel maxima (parabola through the peak and its neighbours) of the gradient.
Detection and tracking make every pass in the same kernels (`pipevision.vision.edges.kernels`);
this module holds what those take: a `SearchFrame`'s `Image`, an `EdgeConfig`'s `Settings`.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from pipevision import lens_kernel
from pipevision.camera import CameraModel
from pipevision.jit_cache import note_compiling
from pipevision.vision.edges import band_fits as bf
from pipevision.vision.edges import band_kernels as bk
from pipevision.vision.edges import band_terminals as bt
from pipevision.vision.edges import kernels as kern
from pipevision.vision.edges import rim
from pipevision.vision.edges.types import EdgeConfig

_NO_ARM = np.zeros((1, 1), bool)


@functools.lru_cache(maxsize=8)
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


@functools.lru_cache(maxsize=8)
def lens_of(camera: CameraModel) -> bk.Lens:
    """The camera's pinhole and distortion as the kernels take them."""
    D = np.array(camera.D, float)  # a writable copy: one compiled signature
    fisheye = camera.distortion_model == "equidistant"
    return bk.Lens(camera.fx, camera.fy, camera.cx, camera.cy, D, fisheye)


@functools.lru_cache(maxsize=8)
def settings_of(cfg: EdgeConfig) -> bk.Settings:
    """The fields of `cfg` the compiled stages read, by name."""
    values = (getattr(cfg, name) for name in bk.Settings._fields)
    return bk.Settings._make(int(v) if isinstance(v, int) else float(v) for v in values)


def distort_px(camera: CameraModel, xu: np.ndarray) -> np.ndarray:
    """(..., 2) distorted pixels of (..., 2) undistorted pixels (K frame)."""
    flat = np.ascontiguousarray(xu, dtype=float).reshape(-1, 2)
    return bk.distort(lens_of(camera), flat).reshape(np.shape(xu))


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
    # image (the kernels' `mask_at` places it)
    roi_at: tuple[int, int, int, int] | None = None

    @functools.cached_property
    def image(self) -> bk.Image:
        """The frame as the kernels take it (C-contiguous arrays of one compiled signature)."""
        h, w = self.roi.shape
        at = np.array((0, 0, w, h) if self.roi_at is None else self.roi_at, np.int64)
        arm = _NO_ARM if self.arm is None else np.ascontiguousarray(self.arm, dtype=bool)
        return bk.Image(
            np.ascontiguousarray(self.bgr), np.asarray(self.gains, np.float32),
            lens_of(self.camera), float(self.scale), np.ascontiguousarray(self.roi, dtype=bool),
            at, arm, self.arm is not None,
        )  # fmt: skip


def offsets_of(window: tuple[float, float], step: float) -> np.ndarray:
    """A pass's sample offsets k over `window` [px], two extra samples at each end."""
    return np.arange(window[0] - 2 * step, window[1] + 2 * step + 1e-9, step)


def kernel_sources() -> list[str]:
    """The edge stage's modules whose kernels numba caches (each has its own cache index)."""
    return [m.__file__ for m in (bf, bt, bk, kern, rim, lens_kernel) if m.__file__]


def warm_up() -> None:
    """Load (or compile) every kernel for the argument types the edge stage passes.

    numba compiles on first call; with `cache=True` that is a load from `__pycache__` (~0.5 s
    for all kernels; the first compile takes ~20-40 s), but it would otherwise fall on the
    first image. `pipevision.vision.image.detect2d.PipeDetector2D` calls this once per process.
    numba invalidates a cached kernel only when its own file changes: after editing one the
    older caches of the others are stale (`make numba-caches` drops them).
    """
    from pipevision.vision.edges.find import _fractions  # (find imports this module)

    note_compiling(kernel_sources(), "edge kernels")

    cam = CameraModel(8, 8, np.array([[8.0, 0, 4], [0, 8.0, 4], [0, 0, 1]]), np.zeros(5))
    roi = np.zeros((4, 4), bool)
    roi[1:3] = True
    s = settings_of(EdgeConfig())
    pts = np.array([[3.0, 2.0 + i] for i in range(4)])
    normals = np.repeat([[0.0, 1.0]], 4, axis=0)
    k = offsets_of((-1.0, 1.0), 0.5)
    limbs = np.array([[0.0, 1.0, -2.0], [0.0, -1.0, 6.0]])
    oa, lut = np.array([4.0, 4.0, 1.0, 0.0, 0.0, 1.0]), undistortion_table(cam, 0.5)
    bk.box_extent(oa, np.array([-2.0, 2.0]), np.array([-1.0, 1.0]), 0.0, lens_of(cam))
    bk.mask_points(roi, lut, 6000)
    bk.mask_points(roi[1:3, 1:3].copy(), lut[1:3, 1:3], 6000)  # a band box's
    distort_px(cam, pts)
    for arm in (None, ~roi):
        im = SearchFrame(np.full((8, 8, 3), 128, np.uint8), np.ones(3), cam, 0.5, roi, arm).image
        vals, g, _ = kern.profiles(im, pts, normals, np.zeros(4), k)
        allowed = kern.material_mask(vals, 0.5, s.min_chroma)
        kern.pick_peaks(k[2:-2], g, kern.INNER, 0.5, 4, 1.5, allowed, True)
        bf.tukey_line(pts, 1.5, limbs[0], True, 1)
        bf.refine_limb(im, pts, limbs[0, :2], limbs[0], np.array([2.0, 1.0]), 4, 1, s)
        bf.track_limbs(im, limbs, oa, 1.0, np.array([-1.0, 0.0, 1.0]), k, 1, True, s)
        bt.find_terminals(im, limbs, pts, pts, np.zeros((0, 3)), _fractions(13), 2.0, 1.0, s)
        bk.roi_fill(im, pts, oa, np.array([-1.0, 1.0]), np.linspace(0.15, 0.85, 5), 8.0)
        bk.in_roi(im, pts)
