"""Single-camera calibration from checkerboard views: intrinsics, distortion, per-view errors."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from pipevision.calibration.corners import Board, Detection
from pipevision.camera import CameraModel
from pipevision.errors import CalibrationError, ConfigError

DISTORTION_FLAGS = {"plumb_bob": 0, "rational_polynomial": cv2.CALIB_RATIONAL_MODEL}
_CRITERIA = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 100, 1e-9)


@dataclass(frozen=True)
class CalibConfig:
    """Options of the checkerboard calibration (mono and stereo)."""

    distortion_model: str = "plumb_bob"  # "plumb_bob" (k1 k2 p1 p2 k3) or "rational_polynomial"
    fix_k3: bool = True  # plumb_bob: hold k3 at 0 (as ROS; Kalibr radtan has no k3)
    min_views: int = 6  # fewer usable views than this is an error
    outlier_ratio: float = 2.0  # a view is an outlier above ratio x median per-view RMS ...
    outlier_sigmas: float = 4.0  # ... and above median + sigmas x robust spread (1.4826 MAD)
    drop_outliers: bool = False  # recalibrate without the outlier views
    fix_intrinsics: bool = False  # stereo: keep the per-camera intrinsics, solve the pose only
    workers: int = 2  # processes for corner detection on large sets
    subpix_window_px: int | None = None  # cornerSubPix half-window; None: 0.4 x corner spacing
    check_grid: bool = True  # repair/reject corners off the grid fit (False: plain OpenCV)

    def __post_init__(self) -> None:
        if self.distortion_model not in DISTORTION_FLAGS:
            raise CalibrationError(
                f"distortion model must be one of {sorted(DISTORTION_FLAGS)}, "
                f"got {self.distortion_model!r}"
            )
        if self.min_views < 3:
            raise CalibrationError(f"min_views must be at least 3, got {self.min_views}")
        if self.subpix_window_px is not None and self.subpix_window_px < 1:
            raise ConfigError(
                f"subpix_window_px must be >= 1 (or None for 0.4 x the corner spacing), "
                f"got {self.subpix_window_px}"
            )
        if self.workers < 1:
            raise ConfigError(f"workers must be >= 1, got {self.workers}")

    @property
    def flags(self) -> int:
        """cv2.calibrateCamera flags for this model."""
        flags = DISTORTION_FLAGS[self.distortion_model]
        if self.fix_k3 and self.distortion_model == "plumb_bob":
            flags |= cv2.CALIB_FIX_K3
        return flags


@dataclass(frozen=True)
class MonoCalibration:
    """One camera calibrated from N checkerboard views."""

    camera: CameraModel  # the calibrated model
    rms_px: float  # RMS reprojection error over all corners [px]
    per_view_rms_px: np.ndarray  # (N,) RMS error of each view [px]
    std_K: np.ndarray  # (4,) standard deviations of fx, fy, cx, cy [px]
    std_D: np.ndarray  # (n,) standard deviations of the distortion coefficients
    Ts_cam_board: np.ndarray  # (N, 4, 4) board pose in the camera in each view
    paths: tuple[str, ...]  # the N image files, in view order


def pose_matrix(rvec: np.ndarray, tvec: np.ndarray) -> np.ndarray:
    """(4, 4) transform from an OpenCV Rodrigues vector and translation."""
    T = np.eye(4)
    T[:3, :3] = cv2.Rodrigues(np.asarray(rvec, float).reshape(3))[0]
    T[:3, 3] = np.asarray(tvec, float).reshape(3)
    return T


def outlier_views(per_view_rms_px: np.ndarray, config: CalibConfig) -> np.ndarray:
    """Indices of views whose RMS error is far above the rest's (see CalibConfig)."""
    e = np.asarray(per_view_rms_px, float).reshape(-1)
    if e.size < 4:
        return np.zeros(0, int)
    med = float(np.median(e))
    sigma = 1.4826 * float(np.median(np.abs(e - med)))
    limit = max(config.outlier_ratio * med, med + config.outlier_sigmas * sigma)
    return np.flatnonzero(e > limit)


def check_image_size(dets: Sequence[Detection], what: str) -> tuple[int, int]:
    """The common (width, height) of the detections' images, or a CalibrationError."""
    sizes = {d.image_size for d in dets}
    if len(sizes) != 1:
        first = dets[0].image_size
        odd = [d.path for d in dets if d.image_size != first]
        raise CalibrationError(
            f"{what} images differ in size: {dets[0].path} is {first[0]}x{first[1]}, but "
            f"{', '.join(odd)} are not; calibrate one camera resolution at a time"
        )
    return dets[0].image_size


def calibrate_camera(
    dets: Sequence[Detection], board: Board, config: CalibConfig, name: str = "camera"
) -> MonoCalibration:
    """Calibrate one camera from its board detections (cv2.calibrateCameraExtended).

    Raises:
        CalibrationError: fewer views than config.min_views, mixed image sizes, or a solver
            failure.
    """
    if len(dets) < config.min_views:
        raise CalibrationError(
            f"{name}: {len(dets)} usable views, at least {config.min_views} needed; "
            "take more images with the whole board in view"
        )
    size = check_image_size(dets, name)
    obj = [board.object_points()] * len(dets)
    img = [d.corners.reshape(-1, 1, 2) for d in dets]
    try:
        rms, K, D, rvecs, tvecs, std_in, _, per_view = cv2.calibrateCameraExtended(
            obj,
            img,
            size,
            np.eye(3),  # ignored without CALIB_USE_INTRINSIC_GUESS
            np.zeros(8),
            flags=config.flags,
            criteria=_CRITERIA,
        )
    except cv2.error as err:
        raise CalibrationError(f"{name}: OpenCV calibrateCamera failed: {err}") from err
    n_d = 8 if config.distortion_model == "rational_polynomial" else 5
    D = np.asarray(D, float).reshape(-1)[:n_d]
    std_in = np.asarray(std_in, float).reshape(-1)
    camera = CameraModel(size[0], size[1], K, D, config.distortion_model, name)
    Ts = np.stack([pose_matrix(r, t) for r, t in zip(rvecs, tvecs, strict=True)])
    return MonoCalibration(
        camera=camera,
        rms_px=float(rms),
        per_view_rms_px=np.asarray(per_view, float).reshape(-1),
        std_K=std_in[:4],
        std_D=std_in[4 : 4 + n_d],
        Ts_cam_board=Ts,
        paths=tuple(d.path for d in dets),
    )


def board_pose(det: Detection, board: Board, camera: CameraModel) -> np.ndarray:
    """(4, 4) T_cam_board of one detection with known intrinsics (solvePnP, refined LM)."""
    obj = board.object_points()
    ok, rvec, tvec = cv2.solvePnP(obj, det.corners, camera.K, camera.D, flags=cv2.SOLVEPNP_IPPE)
    if not ok:
        raise CalibrationError(f"solvePnP failed on {det.path}")
    rvec, tvec = cv2.solvePnPRefineLM(obj, det.corners, camera.K, camera.D, rvec, tvec)
    return pose_matrix(rvec, tvec)


def reprojection_rms(
    det: Detection, board: Board, camera: CameraModel, T_cam_board: np.ndarray
) -> float:
    """RMS distance [px] between the detected corners and the board projected at a pose."""
    P_cam = board.object_points() @ T_cam_board[:3, :3].T + T_cam_board[:3, 3]
    uv = camera.project(P_cam)
    return float(np.sqrt(np.mean(np.sum((uv - det.corners) ** 2, axis=1))))
