"""A calibrated camera: pinhole intrinsics plus lens distortion, OpenCV conventions.

Pixel (u, v): u is the column, v the row; integer coordinates are pixel centres, so the image
spans [-0.5, W - 0.5] x [-0.5, H - 0.5]. The camera frame is the OpenCV optical frame (x right,
y down, z forward). Distortion acts on normalised coordinates (x/z, y/z), as in OpenCV and ROS
(the models are in `pipevision.lens`):

- ``plumb_bob`` (OpenCV default, ROS "plumb_bob"): D = (k1, k2, p1, p2, k3).
- ``rational_polynomial`` (OpenCV CALIB_RATIONAL_MODEL): D = (k1, k2, p1, p2, k3, k4, k5, k6).
- ``equidistant`` (cv2.fisheye, Kalibr "equidistant", ROS "equidistant"): D = (k1, k2, k3, k4).

Image lines are homogeneous (a, b, c) with a^2 + b^2 = 1: a u + b v + c = 0, and
a u + b v + c is the signed distance [px] of (u, v) from the line.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import cv2
import numpy as np
import numpy.typing as npt

from pipevision import lens
from pipevision.array_cache import load_or_compute
from pipevision.errors import ArgumentError, CalibrationError, DegenerateGeometry
from pipevision.lens import DISTORTION_MODELS

__all__ = [
    "DISTORTION_MODELS",
    "CameraModel",
    "back_project_line",
    "line_distance",
    "line_through_points",
    "normalize_line",
]


def _frozen_array(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=float)  # a private copy, so the caller's array stays theirs
    a.setflags(write=False)
    return a


@dataclass(frozen=True)
class CameraModel:
    """One calibrated camera: image size, intrinsics K and distortion D.

    plumb_bob also accepts 4 coefficients (k1, k2, p1, p2: k3 is padded with 0, as ROS and
    Kalibr radtan do). K must have zero skew (K[0, 1] == 0), as OpenCV's projectPoints assumes.
    The arrays are copied and made read-only.
    """

    width: int  # image width [px]
    height: int  # image height [px]
    K: np.ndarray  # (3, 3) intrinsic matrix [[fx, 0, cx], [0, fy, cy], [0, 0, 1]] [px]
    D: np.ndarray  # (n,) distortion coefficients, n set by distortion_model
    distortion_model: str = "plumb_bob"  # one of DISTORTION_MODELS
    name: str = "camera"  # camera_name in ROS files, for messages

    def __post_init__(self) -> None:
        if self.distortion_model not in DISTORTION_MODELS:
            raise CalibrationError(
                f"camera {self.name!r}: unknown distortion_model {self.distortion_model!r}, "
                f"expected one of {DISTORTION_MODELS}"
            )
        if int(self.width) != self.width or int(self.height) != self.height:
            raise CalibrationError(
                f"camera {self.name!r}: image size must be integers, got {self.width}x{self.height}"
            )
        if self.width <= 0 or self.height <= 0:
            raise CalibrationError(
                f"camera {self.name!r}: image size must be positive, got {self.width}x{self.height}"
            )
        object.__setattr__(self, "width", int(self.width))
        object.__setattr__(self, "height", int(self.height))
        K = np.asarray(self.K, dtype=float)
        if K.shape != (3, 3):
            raise CalibrationError(f"camera {self.name!r}: K must be (3, 3), got shape {K.shape}")
        if not np.all(np.isfinite(K)) or K[0, 0] <= 0 or K[1, 1] <= 0:
            raise CalibrationError(
                f"camera {self.name!r}: K needs finite, positive fx and fy, got\n{K}"
            )
        if K[0, 1] != 0 or K[1, 0] != 0 or not np.array_equal(K[2], [0.0, 0.0, 1.0]):
            raise CalibrationError(
                f"camera {self.name!r}: K must be [[fx, 0, cx], [0, fy, cy], [0, 0, 1]] "
                f"(no skew), got\n{K}"
            )
        D = np.asarray(self.D, dtype=float).reshape(-1)
        n = lens.N_COEFFS[self.distortion_model]
        if self.distortion_model == "plumb_bob" and D.size == 4:
            D = np.append(D, 0.0)
        if D.size != n:
            accepted = "4 or 5" if self.distortion_model == "plumb_bob" else str(n)
            raise CalibrationError(
                f"camera {self.name!r}: {self.distortion_model} needs {accepted} distortion "
                f"coefficients, got {D.size}"
            )
        if not np.all(np.isfinite(D)):
            raise CalibrationError(f"camera {self.name!r}: distortion has non-finite values {D}")
        object.__setattr__(self, "K", _frozen_array(K))
        object.__setattr__(self, "D", _frozen_array(D))

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, CameraModel):
            return NotImplemented
        return self._key() == other._key()

    def __hash__(self) -> int:
        return hash(self._key())

    def _key(self) -> tuple:
        return (
            self.width,
            self.height,
            self.K.tobytes(),
            self.D.tobytes(),
            self.distortion_model,
            self.name,
        )

    @property
    def size(self) -> tuple[int, int]:
        """(width, height) [px], the order OpenCV wants."""
        return (self.width, self.height)

    @property
    def fx(self) -> float:
        """Focal length along u [px]."""
        return float(self.K[0, 0])

    @property
    def fy(self) -> float:
        """Focal length along v [px]."""
        return float(self.K[1, 1])

    @property
    def cx(self) -> float:
        """Principal point column [px]."""
        return float(self.K[0, 2])

    @property
    def cy(self) -> float:
        """Principal point row [px]."""
        return float(self.K[1, 2])

    def distort(self, xy: npt.ArrayLike) -> np.ndarray:
        """Apply the lens distortion to (N, 2) undistorted normalised coordinates (x/z, y/z)."""
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        return lens.distort(self.distortion_model, self.D, xy)

    def project(self, P_cam: npt.ArrayLike) -> np.ndarray:
        """Project camera-frame points to distorted pixels.

        Args:
            P_cam: (N, 3) points in this camera's optical frame [m].

        Returns:
            (N, 2) pixel coordinates (u, v) [px]; rows with z <= 0 are nan.
        """
        P_cam = np.asarray(P_cam, dtype=float).reshape(-1, 3)
        z = P_cam[:, 2]
        front = z > 0
        xy = np.full((P_cam.shape[0], 2), np.nan)
        xy[front] = P_cam[front, :2] / z[front, None]
        return self._to_pixels(self.distort(xy))

    def normalize(self, uv: npt.ArrayLike) -> np.ndarray:
        """Undistorted normalised coordinates (x/z, y/z) of (N, 2) distorted pixels.

        The exact inverse of the distortion: |distort(xy) - xy_d| < 1e-14 (~1e-11 px), by
        OpenCV's fixed-point iterations finished and verified with Newton's method.
        Pixels where the distortion has no inverse (beyond the radius where the radial
        polynomial folds back, far outside any sane calibration's image) come back as nan.
        """
        uv = np.asarray(uv, dtype=float).reshape(-1, 2)
        xy_d = np.column_stack([(uv[:, 0] - self.cx) / self.fx, (uv[:, 1] - self.cy) / self.fy])
        return lens.undistort(self.distortion_model, self.D, xy_d)

    def unproject(self, uv: npt.ArrayLike) -> np.ndarray:
        """(N, 3) rays (x, y, 1) in the camera frame through (N, 2) distorted pixels."""
        xy = self.normalize(uv)
        return np.column_stack([xy, np.ones(xy.shape[0])])

    def pixel_rays(self) -> np.ndarray:
        """(H, W, 3) float32 rays (x, y, 1) through every pixel centre, camera frame.

        Computed once per model and cached (read-only; equal models share one array, the last
        4 models are kept). float32 is what open3d's raycaster takes; it loses < 1e-4 px.
        Pixels where the distortion has no inverse are nan.
        """
        return _pixel_rays(self)

    def scaled(self, factor: float) -> CameraModel:
        """The model of this camera's images resized by `factor` (2x2 binning: 0.5).

        The image size is rounded to whole pixels; K follows the pixel-centre convention
        u' = (u + 0.5) * factor - 0.5 with exactly `factor`, so pick factors that divide the size.
        """
        if not factor > 0:
            raise CalibrationError(f"scale factor must be positive, got {factor}")
        w = int(round(self.width * factor))
        h = int(round(self.height * factor))
        return self._resampled(w, h, factor, factor)

    def resized(self, width: int, height: int) -> CameraModel:
        """The model of this camera's images resampled to `width` x `height` [px] (cv2.resize)."""
        if width <= 0 or height <= 0:
            raise CalibrationError(f"resized size must be positive, got {width}x{height}")
        return self._resampled(width, height, width / self.width, height / self.height)

    def _resampled(self, w: int, h: int, sx: float, sy: float) -> CameraModel:
        K = self.K.copy()
        K[0, 0] *= sx
        K[1, 1] *= sy
        K[0, 2] = (K[0, 2] + 0.5) * sx - 0.5
        K[1, 2] = (K[1, 2] + 0.5) * sy - 0.5
        return CameraModel(w, h, K, self.D, self.distortion_model, self.name)

    def undistort_maps(
        self,
        R: np.ndarray | None = None,
        K_new: np.ndarray | None = None,
        size: tuple[int, int] | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """cv2.remap maps from this camera's raw image to an undistorted (rotated) pinhole image.

        Args:
            R: (3, 3) rotation of the new camera from this one (X_new = R X_cam); identity if None.
            K_new: (3, 3) intrinsics of the new image; this K if None.
            size: (width, height) of the new image [px]; this camera's size if None.

        Returns:
            (map_x, map_y), each (h, w) float32: new pixel (u, v) samples raw pixel
            (map_x[v, u], map_y[v, u]).
        """
        R = np.eye(3) if R is None else np.asarray(R, dtype=float)
        K_new = self.K if K_new is None else np.asarray(K_new, dtype=float)
        size = self.size if size is None else (int(size[0]), int(size[1]))
        if self.distortion_model == "equidistant":
            m1, m2 = cv2.fisheye.initUndistortRectifyMap(
                self.K, self.D, R, K_new, size, cv2.CV_32FC1
            )
        else:
            m1, m2 = cv2.initUndistortRectifyMap(self.K, self.D, R, K_new, size, cv2.CV_32FC1)
        return m1, m2

    def _to_pixels(self, xy_d: np.ndarray) -> np.ndarray:
        return np.column_stack([self.fx * xy_d[:, 0] + self.cx, self.fy * xy_d[:, 1] + self.cy])


@lru_cache(maxsize=4)
def _pixel_rays(camera: CameraModel) -> np.ndarray:
    """The rays of every pixel: from the disk cache (`array_cache`) or computed."""
    w, h = camera.width, camera.height

    def compute() -> np.ndarray:
        u, v = np.meshgrid(np.arange(w, dtype=float), np.arange(h, dtype=float))
        rays = camera.unproject(np.column_stack([u.ravel(), v.ravel()]))
        return rays.reshape(h, w, 3).astype(np.float32)

    key = repr((w, h, camera.distortion_model)).encode() + camera.K.tobytes() + camera.D.tobytes()
    sources = (__file__, lens.__file__, _LENS_KERNEL)
    rays = load_or_compute("rays", key, sources, compute, (h, w, 3), np.float32)
    rays.setflags(write=False)
    return rays


_LENS_KERNEL = str(Path(lens.__file__).with_name("lens_kernel.py"))


def normalize_line(line: npt.ArrayLike) -> np.ndarray:
    """Scale a homogeneous image line (a, b, c) so that a^2 + b^2 = 1."""
    line = np.asarray(line, dtype=float).reshape(3)
    n = np.hypot(line[0], line[1])
    if n == 0:
        raise DegenerateGeometry(f"line {line} has a = b = 0: it is the line at infinity")
    return line / n


def line_through_points(uv1: npt.ArrayLike, uv2: npt.ArrayLike) -> np.ndarray:
    """The (3,) line (a, b, c), a^2 + b^2 = 1, through two distinct pixels (u, v).

    Its normal (a, b) is (-dv, du) for the unit direction (du, dv) from uv1 to uv2 (on screen,
    with v down, a clockwise turn); points on that side have positive signed distance.
    """
    p1 = np.append(np.asarray(uv1, dtype=float).reshape(2), 1.0)
    p2 = np.append(np.asarray(uv2, dtype=float).reshape(2), 1.0)
    return normalize_line(np.cross(p1, p2))


def line_distance(line: npt.ArrayLike, uv: npt.ArrayLike) -> np.ndarray:
    """(N,) signed distances [px] of (N, 2) pixels from a line normalised with a^2 + b^2 = 1."""
    line = np.asarray(line, dtype=float).reshape(3)
    return np.asarray(uv, dtype=float).reshape(-1, 2) @ line[:2] + line[2]


def back_project_line(line: npt.ArrayLike, P: npt.ArrayLike) -> np.ndarray:
    """The plane through the camera centre that projects onto an image line.

    Args:
        line: (3,) homogeneous image line (a, b, c) in the image P projects to.
        P: (3, 4) projection matrix from some frame f to that image (e.g. rect.P1 from `rect`).

    Returns:
        (4,) plane pi = P^T l in frame f, scaled so its normal pi[:3] is unit: a point X_f is on
        the plane when pi[:3] @ X_f + pi[3] == 0, and the value is the signed distance [m].
        Its positive side is the one that projects to the line's positive side (for points in
        front of the camera).
    """
    P = np.asarray(P, dtype=float)
    if P.shape != (3, 4):
        raise ArgumentError(f"P must be (3, 4), got shape {P.shape}")
    plane = P.T @ np.asarray(line, dtype=float).reshape(3)
    n = np.linalg.norm(plane[:3])
    if n == 0:
        raise DegenerateGeometry("P^T l has a zero normal: P is degenerate")
    return plane / n
