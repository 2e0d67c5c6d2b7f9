"""A calibrated stereo pair, its rectification and triangulation in the rectified frame.

Frames: `cam` is the left camera's optical frame, `cam_right` the right one's; `rect` is the
left rectified frame (X_rect = R1 X_cam) and `rect_right` the right one (X_rect_right =
R2 X_cam_right = X_rect - (baseline, 0, 0) for a horizontal rig). Rectified images are
undistorted pinhole images with the intrinsics P1[:, :3] (= P2[:, :3]), rows aligned.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import cv2
import numpy as np
import numpy.typing as npt

from pipevision.camera import CameraModel, _frozen_array
from pipevision.errors import ArgumentError, CalibrationError
from pipevision.transforms import check_T, invert_T, make_T


def _frozen(a: np.ndarray, shape: tuple[int, ...], name: str) -> np.ndarray:
    a = _frozen_array(a)
    if a.shape != shape:
        raise CalibrationError(f"{name} must have shape {shape}, got {a.shape}")
    return a


@dataclass(frozen=True)
class StereoRig:
    """Two calibrated cameras with the same image size and their relative pose."""

    left: CameraModel  # the reference camera: frame `cam`
    right: CameraModel  # frame `cam_right`
    T_right_left: np.ndarray  # (4, 4) maps left-camera points into the right camera frame

    def __post_init__(self) -> None:
        try:
            T = check_T(self.T_right_left, "T_right_left")
        except ValueError as err:
            raise CalibrationError(f"{err}; pass a rigid transform") from err
        if self.left.size != self.right.size:
            raise CalibrationError(
                f"left camera is {self.left.width}x{self.left.height} but right camera is "
                f"{self.right.width}x{self.right.height}; a stereo rig needs equal image sizes"
            )
        if np.linalg.norm(T[:3, 3]) == 0:
            raise CalibrationError("T_right_left has zero translation: the baseline must be > 0")
        object.__setattr__(self, "T_right_left", _frozen(T, (4, 4), "T_right_left"))

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, StereoRig):
            return NotImplemented
        return (
            self.left == other.left
            and self.right == other.right
            and np.array_equal(self.T_right_left, other.T_right_left)
        )

    def __hash__(self) -> int:
        return hash((self.left, self.right, self.T_right_left.tobytes()))

    @property
    def baseline(self) -> float:
        """Distance between the two camera centres [m]."""
        return float(np.linalg.norm(self.T_right_left[:3, 3]))

    @property
    def T_left_right(self) -> np.ndarray:
        """(4, 4) pose of the right camera in the left camera frame."""
        return invert_T(self.T_right_left)

    def scaled(self, factor: float) -> StereoRig:
        """The rig of images resized by `factor` (2x2 binning: 0.5); see CameraModel.scaled."""
        return StereoRig(self.left.scaled(factor), self.right.scaled(factor), self.T_right_left)

    def rectify(self, alpha: float = 0.0) -> Rectification:
        """Rectify the pair with cv2.stereoRectify (CALIB_ZERO_DISPARITY), same image size.

        Args:
            alpha: 0 keeps only valid pixels (zoomed in), 1 keeps every source pixel (black
                borders). For equidistant cameras it is cv2.fisheye.stereoRectify's `balance`
                (same range, similar but not identical meaning).

        Returns:
            The Rectification, with P2[0, 3] = -fx' * baseline.
        """
        if not 0.0 <= alpha <= 1.0:
            raise CalibrationError(f"alpha must be in [0, 1], got {alpha}")
        models = {self.left.distortion_model, self.right.distortion_model}
        R = np.ascontiguousarray(self.T_right_left[:3, :3])
        t = np.ascontiguousarray(self.T_right_left[:3, 3]).reshape(3, 1)
        lc, rc = self.left, self.right
        if models == {"equidistant"}:
            R1, R2, P1, P2, Q = cv2.fisheye.stereoRectify(
                lc.K, lc.D, rc.K, rc.D, lc.size, R, t,
                flags=cv2.fisheye.CALIB_ZERO_DISPARITY, balance=alpha, fov_scale=1.0,
            )  # fmt: skip
        elif "equidistant" in models:
            raise CalibrationError(
                f"cannot rectify a pair mixing distortion models {sorted(models)}: OpenCV "
                "rectifies equidistant (fisheye) cameras only with each other"
            )
        else:
            R1, R2, P1, P2, Q, _, _ = cv2.stereoRectify(
                lc.K, lc.D, rc.K, rc.D, lc.size, R, t, flags=cv2.CALIB_ZERO_DISPARITY, alpha=alpha
            )
        return Rectification(R1, R2, P1, P2, Q, lc.size, lc, rc)


MAX_BASELINE_M = 5.0  # no stereo rig's baseline is longer (millimetres written as metres)


def swapped_cameras(rig: StereoRig) -> float:
    """How far [m] the right camera sits to the LEFT of the left one (0.0 when it does not).

    The convention: the right camera's centre in the left camera frame, T_left_right's
    translation, has x > 0 (ROS: right.yaml's projection Tx = -fx' * baseline < 0). A rig
    whose centre is mostly along -x has its cameras swapped; a vertical rig (|y| > |x|) is
    not judged.
    """
    x, y = rig.T_left_right[:2, 3]
    return float(-x) if x < 0 and abs(x) >= abs(y) else 0.0


@dataclass(frozen=True, eq=False)
class Rectification:
    """Rectifying rotations and projections of a stereo pair (as cv2.stereoRectify returns them)."""

    R1: np.ndarray  # (3, 3) X_rect = R1 X_cam
    R2: np.ndarray  # (3, 3) X_rect_right = R2 X_cam_right
    P1: np.ndarray  # (3, 4) projection from `rect` to the left rectified image
    P2: np.ndarray  # (3, 4) projection from `rect` to the right rectified image, P2[0, 3] = -fx' B
    Q: np.ndarray  # (4, 4) disparity-to-depth matrix: Q @ (u, v, d, 1) ~ (X, Y, Z, 1) in `rect`
    size: tuple[int, int]  # (width, height) of the rectified images [px]
    left: CameraModel  # the raw cameras the maps sample from
    right: CameraModel

    def __post_init__(self) -> None:
        for name, shape in (("R1", (3, 3)), ("R2", (3, 3)), ("P1", (3, 4)), ("P2", (3, 4))):
            object.__setattr__(self, name, _frozen(getattr(self, name), shape, name))
        object.__setattr__(self, "Q", _frozen(self.Q, (4, 4), "Q"))
        object.__setattr__(self, "size", (int(self.size[0]), int(self.size[1])))

    @classmethod
    def from_projections(
        cls,
        left: CameraModel,
        right: CameraModel,
        R1: np.ndarray,
        R2: np.ndarray,
        P1: np.ndarray,
        P2: np.ndarray,
    ) -> Rectification:
        """Build a Rectification from given R1, R2, P1, P2 (e.g. a ROS pair), Q as OpenCV's."""
        P1 = np.asarray(P1, dtype=float)
        P2 = np.asarray(P2, dtype=float)
        f, cx1, cy, cx2 = P1[0, 0], P1[0, 2], P1[1, 2], P2[0, 2]
        Tx = P2[0, 3] / P2[0, 0]  # -baseline [m]
        if Tx == 0:
            raise CalibrationError("P2[0, 3] is 0: not the right camera of a horizontal pair")
        Q = np.array(
            [
                [1.0, 0.0, 0.0, -cx1],
                [0.0, 1.0, 0.0, -cy],
                [0.0, 0.0, 0.0, f],
                [0.0, 0.0, -1.0 / Tx, (cx1 - cx2) / Tx],
            ]
        )
        return cls(R1, R2, P1, P2, Q, left.size, left, right)

    @property
    def K_rect(self) -> np.ndarray:
        """(3, 3) intrinsics of the left rectified image."""
        return np.array(self.P1[:, :3])

    @property
    def baseline(self) -> float:
        """Baseline [m] from P2 (horizontal rigs)."""
        return float(-self.P2[0, 3] / self.P2[0, 0])

    @property
    def T_rect_cam(self) -> np.ndarray:
        """(4, 4) maps left camera (`cam`) points into the left rectified frame `rect`."""
        return make_T(self.R1, np.zeros(3))

    @property
    def T_cam_rect(self) -> np.ndarray:
        """(4, 4) maps `rect` points into the left camera frame `cam`."""
        return make_T(self.R1.T, np.zeros(3))

    def camera_rect(self, side: str = "left") -> CameraModel:
        """Distortion-free pinhole model of one rectified image (frame `rect` or `rect_right`)."""
        cam = self._side(side)
        P = self.P1 if side == "left" else self.P2
        return CameraModel(
            self.size[0], self.size[1], P[:, :3], np.zeros(5), "plumb_bob", f"{cam.name}_rect"
        )

    def rectify_points(self, uv: npt.ArrayLike, side: str = "left") -> np.ndarray:
        """(N, 2) rectified pixels of (N, 2) raw (distorted) pixels of camera `side`."""
        cam = self._side(side)
        R, P = (self.R1, self.P1) if side == "left" else (self.R2, self.P2)
        rays = cam.unproject(uv) @ R.T
        with np.errstate(invalid="ignore", divide="ignore"):
            return (rays @ P[:, :3].T)[:, :2] / rays[:, 2:3]

    @cached_property
    def _maps(self) -> tuple[tuple[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]:
        m1 = self.left.undistort_maps(self.R1, self.P1[:, :3], self.size)
        m2 = self.right.undistort_maps(self.R2, self.P2[:, :3], self.size)
        for m in (*m1, *m2):
            m.setflags(write=False)
        return m1, m2

    def maps(self) -> tuple[tuple[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]:
        """((map1x, map1y), (map2x, map2y)) float32 (H, W) for cv2.remap, cached, read-only.

        `cv2.remap(left_raw, map1x, map1y, cv2.INTER_LINEAR)` is the left rectified image.
        """
        return self._maps

    def _side(self, side: str) -> CameraModel:
        if side not in ("left", "right"):
            raise ArgumentError(f"side must be 'left' or 'right', got {side!r}")
        return self.left if side == "left" else self.right


def triangulate(
    rect: Rectification, uv_left_rect: npt.ArrayLike, uv_right_rect: npt.ArrayLike
) -> np.ndarray:
    """Triangulate matched rectified pixels of a horizontal rig.

    Depth from disparity, Z = fx' B / (u_l - u_r - (cx1 - cx2)); the row is the mean of both
    rows (they differ only by noise after rectification).

    Args:
        rect: the rectification the pixels are in.
        uv_left_rect: (N, 2) pixels in the left rectified image [px].
        uv_right_rect: (N, 2) matching pixels in the right rectified image [px].

    Returns:
        (N, 3) points in the `rect` frame [m]; nan where the disparity is not positive.
    """
    uv_l = np.asarray(uv_left_rect, dtype=float).reshape(-1, 2)
    uv_r = np.asarray(uv_right_rect, dtype=float).reshape(-1, 2)
    if uv_l.shape != uv_r.shape:
        raise ArgumentError(f"left and right pixels differ in shape: {uv_l.shape} vs {uv_r.shape}")
    P1, P2 = rect.P1, rect.P2
    fx, fy, cx1, cy, cx2 = P1[0, 0], P1[1, 1], P1[0, 2], P1[1, 2], P2[0, 2]
    d = uv_l[:, 0] - uv_r[:, 0] - (cx1 - cx2)
    d = np.where(d > 0, d, np.nan)
    Z = fx * rect.baseline / d
    X = (uv_l[:, 0] - cx1) * Z / fx
    Y = (0.5 * (uv_l[:, 1] + uv_r[:, 1]) - cy) * Z / fy
    return np.column_stack([X, Y, Z])
