"""A calibrated camera: pinhole intrinsics plus lens distortion, OpenCV conventions.

Pixel (u, v): u is the column, v the row; integer coordinates are pixel centres, so the image
spans [-0.5, W - 0.5] x [-0.5, H - 0.5]. The camera frame is the OpenCV optical frame (x right,
y down, z forward). Distortion acts on normalised coordinates (x/z, y/z), as in OpenCV and ROS:

- ``plumb_bob`` (OpenCV default, ROS "plumb_bob"): D = (k1, k2, p1, p2, k3).
- ``rational_polynomial`` (OpenCV CALIB_RATIONAL_MODEL): D = (k1, k2, p1, p2, k3, k4, k5, k6).
- ``equidistant`` (cv2.fisheye, Kalibr "equidistant", ROS "equidistant"): D = (k1, k2, k3, k4).

Image lines are homogeneous (a, b, c) with a^2 + b^2 = 1: a u + b v + c = 0, and
a u + b v + c is the signed distance [px] of (u, v) from the line.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import cv2
import numpy as np
import numpy.typing as npt

from pipevision.errors import CalibrationError

DISTORTION_MODELS = ("plumb_bob", "rational_polynomial", "equidistant")
_N_COEFFS = {"plumb_bob": 5, "rational_polynomial": 8, "equidistant": 4}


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
        n = _N_COEFFS[self.distortion_model]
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
        return _distort(self.distortion_model, self.D, xy)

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
        return _undistort(self.distortion_model, self.D, xy_d)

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
    u, v = np.meshgrid(np.arange(camera.width, dtype=float), np.arange(camera.height, dtype=float))
    rays = camera.unproject(np.column_stack([u.ravel(), v.ravel()]))
    rays = rays.reshape(camera.height, camera.width, 3).astype(np.float32)
    rays.setflags(write=False)
    return rays


def _radial_tangential(D: np.ndarray, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """plumb_bob / rational_polynomial distortion of (N, 2) xy and its (N, 2, 2) Jacobian."""
    k1, k2, p1, p2, k3 = D[:5]
    k4, k5, k6 = D[5:8] if D.size == 8 else (0.0, 0.0, 0.0)
    x, y = xy[:, 0], xy[:, 1]
    r2 = x * x + y * y
    num = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
    den = 1.0 + r2 * (k4 + r2 * (k5 + r2 * k6))
    g = num / den
    xd = x * g + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x)
    yd = y * g + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y
    out = np.column_stack([xd, yd])
    # dg / d(r2), then the chain rule through r2 = x^2 + y^2
    dg = (k1 + r2 * (2.0 * k2 + 3.0 * k3 * r2)) / den - num * (
        k4 + r2 * (2.0 * k5 + 3.0 * k6 * r2)
    ) / (den * den)
    J = np.empty((xy.shape[0], 2, 2))
    J[:, 0, 0] = g + 2.0 * x * x * dg + 2.0 * p1 * y + 6.0 * p2 * x
    J[:, 0, 1] = 2.0 * x * y * dg + 2.0 * p1 * x + 2.0 * p2 * y
    J[:, 1, 0] = 2.0 * x * y * dg + 2.0 * p1 * x + 2.0 * p2 * y
    J[:, 1, 1] = g + 2.0 * y * y * dg + 6.0 * p1 * y + 2.0 * p2 * x
    return out, J


def _theta_d(D: np.ndarray, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Equidistant distorted angle theta_d(theta) and its derivative d theta_d / d theta."""
    k1, k2, k3, k4 = D
    t2 = theta * theta
    poly = 1.0 + t2 * (k1 + t2 * (k2 + t2 * (k3 + t2 * k4)))
    dpoly = 1.0 + t2 * (3.0 * k1 + t2 * (5.0 * k2 + t2 * (7.0 * k3 + t2 * 9.0 * k4)))
    return theta * poly, dpoly


def _distort(model: str, D: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """Distorted normalised coordinates of (N, 2) undistorted ones (nan stays nan)."""
    if model != "equidistant":
        return _radial_tangential(D, xy)[0]
    r = np.hypot(xy[:, 0], xy[:, 1])
    theta_d, _ = _theta_d(D, np.arctan(r))
    with np.errstate(invalid="ignore", divide="ignore"):
        scale = np.where(r > 1e-15, theta_d / r, 1.0)  # theta_d / r -> 1 at the centre
    return xy * scale[:, None]


@lru_cache(maxsize=32)
def _fold_radius(model: str, D_bytes: bytes) -> float:
    """Where the radial mapping first stops increasing: r for pinhole models, theta for fisheye.

    Undistorted points beyond it have no unique inverse (their images fold back onto nearer
    ones); inf when the mapping increases over the whole range searched.
    """
    D = np.frombuffer(D_bytes)
    if model == "equidistant":
        theta = np.linspace(0.0, np.pi / 2, 20001)
        slope = _theta_d(D, theta)[1]
        grid = theta
    else:
        grid = np.linspace(0.0, 20.0, 200001)  # r = 20: 87 deg off axis
        zeros = np.zeros_like(grid)
        _, J = _radial_tangential(
            np.append(D[:2], [0.0, 0.0, *D[4:]]), np.column_stack([grid, zeros])
        )
        slope = J[:, 0, 0]  # d(r g(r^2)) / dr along the x axis, tangential terms dropped
    bad = np.flatnonzero(~(slope > 0))
    return float(grid[bad[0]]) if bad.size else np.inf


_NEWTON_ITERATIONS = 40
_CV_CRITERIA = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 20, 1e-15)
_NEWTON_TOL = 1e-14  # |distort(xy) - xy_d| to reach [normalised]; x 1150 px ~ 1e-11 px


def _undistort(model: str, D: np.ndarray, xy_d: np.ndarray) -> np.ndarray:
    """Invert the distortion of (N, 2) distorted normalised coordinates by Newton iterations.

    Only the branch inside the fold radius (where the radial mapping still increases, and
    theta < pi/2 for equidistant) is a valid inverse; points without one come back as nan.
    """
    if model == "equidistant":
        return _undistort_equidistant(D, xy_d)
    # OpenCV's fixed-point iterations (C++, fast) usually converge already; Newton then only
    # verifies (and finishes where they did not). Where that start is bad, start again from
    # the distorted point.
    finite = np.all(np.isfinite(xy_d), axis=1)
    start = xy_d.copy()
    if finite.any():
        start[finite] = _opencv_undistort(xy_d[finite], D)
    r_fold = _fold_radius(model, D.tobytes())
    xy, ok = _newton_radial_tangential(D, xy_d, start, r_fold)
    retry = finite & ~ok
    if retry.any():
        xy[retry], ok[retry] = _newton_radial_tangential(D, xy_d[retry], xy_d[retry], r_fold)
    xy[~ok] = np.nan
    return xy


def _opencv_undistort(xy_d: np.ndarray, D: np.ndarray) -> np.ndarray:
    src = np.ascontiguousarray(xy_d).reshape(-1, 1, 2)
    try:
        out = cv2.undistortPoints(src, np.eye(3), D, criteria=_CV_CRITERIA)
    except (TypeError, cv2.error):  # OpenCV 4.x: no criteria, 5 iterations; Newton finishes
        out = cv2.undistortPoints(src, np.eye(3), D)
    return out.reshape(-1, 2)


def _newton_radial_tangential(
    D: np.ndarray, xy_d: np.ndarray, start: np.ndarray, r_fold: float
) -> tuple[np.ndarray, np.ndarray]:
    """Newton-solve distort(xy) = xy_d from `start`; returns xy and a (N,) valid flag.

    Valid: converged, inside the fold radius and with a positive Jacobian determinant.
    """
    xy = start.copy()
    ok = np.zeros(xy.shape[0], dtype=bool)
    active = np.all(np.isfinite(xy), axis=1)
    for _ in range(_NEWTON_ITERATIONS):
        if not active.any():
            break
        idx = np.flatnonzero(active)
        f, J = _radial_tangential(D, xy[idx])
        res = f - xy_d[idx]
        det = J[:, 0, 0] * J[:, 1, 1] - J[:, 0, 1] * J[:, 1, 0]
        with np.errstate(invalid="ignore"):
            # relative beyond |xy_d| = 1, where round-off in r^6 grows
            tol = _NEWTON_TOL * np.maximum(1.0, np.max(np.abs(xy_d[idx]), axis=1))
            converged = np.max(np.abs(res), axis=1) < tol
        inside = np.hypot(xy[idx, 0], xy[idx, 1]) < r_fold
        ok[idx[converged & (det > 0) & inside]] = True
        active[idx[converged]] = False
        go = ~converged
        idx, res, J, det = idx[go], res[go], J[go], det[go]
        with np.errstate(invalid="ignore", divide="ignore"):
            xy[idx, 0] -= (J[:, 1, 1] * res[:, 0] - J[:, 0, 1] * res[:, 1]) / det
            xy[idx, 1] -= (-J[:, 1, 0] * res[:, 0] + J[:, 0, 0] * res[:, 1]) / det
        active[idx[~np.all(np.isfinite(xy[idx]), axis=1)]] = False
    return xy, ok


def _undistort_equidistant(D: np.ndarray, xy_d: np.ndarray) -> np.ndarray:
    """Invert the equidistant model: solve theta_d(theta) = |xy_d|, then r = tan(theta)."""
    r_d = np.hypot(xy_d[:, 0], xy_d[:, 1])
    theta = np.minimum(r_d, 1.5)
    active = np.isfinite(theta)
    for _ in range(_NEWTON_ITERATIONS):
        if not active.any():
            break
        idx = np.flatnonzero(active)
        td, dtd = _theta_d(D, theta[idx])
        res = td - r_d[idx]
        with np.errstate(invalid="ignore"):
            converged = ~(np.abs(res) >= _NEWTON_TOL)  # nan stops too
        active[idx[converged]] = False
        with np.errstate(invalid="ignore", divide="ignore"):
            theta[idx[~converged]] -= res[~converged] / dtd[~converged]
    td, _ = _theta_d(D, theta)
    theta_fold = min(_fold_radius("equidistant", D.tobytes()), np.pi / 2)
    with np.errstate(invalid="ignore"):
        bad = ~(np.abs(td - r_d) < _NEWTON_TOL) | ~(theta >= 0) | ~(theta < theta_fold)
    with np.errstate(invalid="ignore", divide="ignore"):
        scale = np.where(r_d > 1e-15, np.tan(theta) / r_d, 1.0)
    xy = xy_d * scale[:, None]
    xy[bad] = np.nan
    return xy


def normalize_line(line: npt.ArrayLike) -> np.ndarray:
    """Scale a homogeneous image line (a, b, c) so that a^2 + b^2 = 1."""
    line = np.asarray(line, dtype=float).reshape(3)
    n = np.hypot(line[0], line[1])
    if n == 0:
        raise ValueError(f"line {line} has a = b = 0: it is the line at infinity")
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
        raise ValueError(f"P must be (3, 4), got shape {P.shape}")
    plane = P.T @ np.asarray(line, dtype=float).reshape(3)
    n = np.linalg.norm(plane[:3])
    if n == 0:
        raise ValueError("P^T l has a zero normal: P is degenerate")
    return plane / n
