"""The 2D half of the vision pipeline: pipe contour lines in each image of a stereo pair.

Per image: resize to the ROI resolution (half, as MARIS' binning), grey-world gains there,
the HSV ROI with the arm removed, then the limbs and terminals at full resolution in thin
bands around the coarse edges (`pipevision.vision.edges.find`; its numba kernels and undistortion
table are loaded when a detector is built). Per pair: the arm mask of each camera from the
joint state (`pipevision.vision.image.armmask`), then both images. Every stage's time is
measured and
the stage that found nothing says why (`Diagnostics`).

Output lines are in each camera's UNDISTORTED pixel frame of its own K, signed with the pipe
on their positive side: the plane through that camera's centre is K^T l, in that camera's
frame (`pipevision.camera.back_project_line(l, K @ [I | 0])`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import cv2
import numpy as np

from pipevision.camera import CameraModel
from pipevision.errors import ConfigError, ImageError
from pipevision.robot_protocol import RobotLike
from pipevision.stereo import StereoRig
from pipevision.vision.edges.find import EdgeConfig, Line2D, PipeLines, find_pipe_lines
from pipevision.vision.edges.profiles import undistortion_table
from pipevision.vision.edges.profiles import warm_up as _warm_up_edge_kernels
from pipevision.vision.image.armmask import ArmMaskConfig, ArmMasker
from pipevision.vision.image.color import GreyWorldConfig, apply_gains, grey_world_gains
from pipevision.vision.image.roi import RoiConfig, RoiResult, find_roi


@dataclass(frozen=True)
class Detect2DConfig:
    """Settings of every 2D stage."""

    grey: GreyWorldConfig = field(default_factory=GreyWorldConfig)
    roi: RoiConfig = field(default_factory=RoiConfig)
    edges: EdgeConfig = field(default_factory=EdgeConfig)
    arm: ArmMaskConfig = field(default_factory=ArmMaskConfig)
    roi_scale: float = 0.5  # resolution of the grey-world, ROI and mask stages (MARIS: 0.5)

    def __post_init__(self) -> None:
        if not 0.0 < self.roi_scale <= 1.0:
            raise ConfigError(f"roi_scale must be in (0, 1], got {self.roi_scale}")


@dataclass(frozen=True)
class Diagnostics:
    """What each stage did for one image."""

    stage: str  # the last stage that ran: "roi" or "edges"
    reason: str | None  # why nothing was found (None when found)
    gains: np.ndarray  # (3,) grey-world gains (B, G, R)
    n_blobs: int  # ROI candidates
    blob_index: int  # the candidate that gave the lines (-1: none)
    times_ms: dict[str, float]  # per stage wall time [ms]: resize, grey, roi, edges


@dataclass(frozen=True)
class Detection2D:
    """The pipe's lines in one image (or why not), its ROI and diagnostics."""

    lines: PipeLines | None
    roi: RoiResult
    diagnostics: Diagnostics

    @property
    def found(self) -> bool:
        """True when both limbs were found."""
        return self.lines is not None

    @property
    def upper(self) -> Line2D | None:
        """The upper limb, or None."""
        return None if self.lines is None else self.lines.upper

    @property
    def lower(self) -> Line2D | None:
        """The lower limb, or None."""
        return None if self.lines is None else self.lines.lower

    @property
    def terminal(self) -> Line2D | None:
        """The strongest terminal line, or None."""
        return None if self.lines is None else self.lines.terminal


_WARM: list[bool] = []


def _warm_up_kernels() -> None:
    """Load the edge stage's compiled kernels once per process, before the first image."""
    if not _WARM:
        _warm_up_edge_kernels()
        _WARM.append(True)


class PipeDetector2D:
    """Finds the pipe's lines in the images of one camera.

    Args:
        camera: the full-resolution model of the camera (images must have its size).
        cfg: stage settings; defaults to `Detect2DConfig()`.
    """

    def __init__(self, camera: CameraModel, cfg: Detect2DConfig | None = None) -> None:
        self.camera = camera
        self.cfg = cfg or Detect2DConfig()
        self.roi_camera = camera.scaled(self.cfg.roi_scale)
        # the edge stage's lookups, built now rather than on the first image
        _warm_up_kernels()
        undistortion_table(camera, round(self.roi_camera.width / camera.width, 6))

    def detect(self, bgr: np.ndarray, arm_mask: np.ndarray | None = None) -> Detection2D:
        """Detect the pipe in one raw (distorted) BGR image.

        Args:
            bgr: (H, W, 3) uint8 image of this camera at full resolution.
            arm_mask: optional bool arm mask with its margin, at ROI resolution (preferred,
                `roi_camera`'s size) or at full resolution.

        Raises:
            ImageError: the image or mask does not have the camera's size.
        """
        cam, rc = self.camera, self.roi_camera
        bgr = np.asarray(bgr)
        if bgr.shape != (cam.height, cam.width, 3) or bgr.dtype != np.uint8:
            raise ImageError(
                f"camera {cam.name!r} takes {cam.width}x{cam.height} uint8 BGR images, got "
                f"shape {bgr.shape} {bgr.dtype}; pass the matching calibration"
            )
        arm = self._arm_at_roi(arm_mask)
        times: dict[str, float] = {}
        t0 = time.perf_counter()
        small = bgr
        if (rc.width, rc.height) != (cam.width, cam.height):
            small = cv2.resize(bgr, (rc.width, rc.height), interpolation=cv2.INTER_AREA)
        t1 = time.perf_counter()
        gains = grey_world_gains(small, self.cfg.grey, None if arm is None else ~arm)
        restored = apply_gains(small, gains)
        t2 = time.perf_counter()
        roi = find_roi(restored, self.cfg.roi, arm)
        t3 = time.perf_counter()
        times.update(resize=(t1 - t0) * 1e3, grey=(t2 - t1) * 1e3, roi=(t3 - t2) * 1e3)
        if not roi.found:
            diag = Diagnostics("roi", roi.reason, gains, 0, -1, times)
            return Detection2D(None, roi, diag)
        hulls = [b.hull for b in roi.blobs]
        res = find_pipe_lines(bgr, gains, cam, roi.mask, hulls, arm, self.cfg.edges)
        times["edges"] = (time.perf_counter() - t3) * 1e3
        diag = Diagnostics("edges", res.reason, gains, len(roi.blobs), res.blob_index, times)
        return Detection2D(res.lines, roi, diag)

    def _arm_at_roi(self, arm_mask: np.ndarray | None) -> np.ndarray | None:
        if arm_mask is None:
            return None
        m = np.asarray(arm_mask, dtype=bool)
        rc, cam = self.roi_camera, self.camera
        if m.shape == (rc.height, rc.width):
            return m
        if m.shape == (cam.height, cam.width):
            small = cv2.resize(
                m.astype(np.uint8), (rc.width, rc.height), interpolation=cv2.INTER_AREA
            )
            return small > 0
        raise ImageError(
            f"arm mask is {m.shape[1]}x{m.shape[0]}; expected {rc.width}x{rc.height} (ROI) "
            f"or {cam.width}x{cam.height} (full resolution)"
        )


@dataclass(frozen=True)
class StereoDetection2D:
    """Both images' 2D detections; lines are in each camera's own undistorted frame."""

    left: Detection2D
    right: Detection2D
    arm_mask_ms: float  # time to reproject the arm into both images [ms]
    arm_masks: tuple[np.ndarray | None, np.ndarray | None] = (None, None)  # ROI-resolution bool

    @property
    def found(self) -> bool:
        """True when both images gave a limb pair."""
        return self.left.found and self.right.found


class StereoDetector2D:
    """The 2D stages for a stereo pair, with the arm reprojected into both images.

    Args:
        rig: the full-resolution stereo rig.
        robot: a `RobotModel` for the arm mask (None: no arm masking).
        cfg: stage settings.
        T_base_cam: (4, 4) left camera in the arm base (None: the robot model's).
    """

    def __init__(
        self,
        rig: StereoRig,
        robot: RobotLike | None = None,
        cfg: Detect2DConfig | None = None,
        T_base_cam: np.ndarray | None = None,
    ) -> None:
        self.rig = rig
        self.cfg = cfg or Detect2DConfig()
        self.detectors = (
            PipeDetector2D(rig.left, self.cfg),
            PipeDetector2D(rig.right, self.cfg),
        )
        self.masker = None if robot is None else ArmMasker(robot, self.cfg.arm, T_base_cam)
        self._T_cam_camx = (np.eye(4), rig.T_left_right)

    def arm_masks(
        self, q_arm: np.ndarray, q_fingers: np.ndarray | float | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """(h, w) bool arm masks of the left and right images at ROI resolution."""
        if self.masker is None:
            raise ConfigError("no robot model given: pass robot= to mask the arm")
        s = self.cfg.roi_scale
        left, right = (
            self.masker.mask(q_arm, d.roi_camera, T, q_fingers, scale=s)
            for d, T in zip(self.detectors, self._T_cam_camx, strict=True)
        )
        return left, right

    def detect(
        self,
        left: np.ndarray,
        right: np.ndarray,
        q_arm: np.ndarray | None = None,
        q_fingers: np.ndarray | float | None = None,
    ) -> StereoDetection2D:
        """Detect the pipe in both raw images; the arm is masked when q_arm is given."""
        t0 = time.perf_counter()
        masks: tuple[np.ndarray | None, np.ndarray | None] = (None, None)
        if q_arm is not None and self.masker is not None:
            masks = self.arm_masks(q_arm, q_fingers)
        arm_ms = (time.perf_counter() - t0) * 1e3
        dl = self.detectors[0].detect(left, masks[0])
        dr = self.detectors[1].detect(right, masks[1])
        return StereoDetection2D(dl, dr, arm_ms, masks)
