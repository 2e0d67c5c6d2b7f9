"""The 2D half of the vision pipeline: pipe contour lines in each image of a stereo pair.

Per image: resize to the ROI resolution (half, as MARIS' binning), grey-world gains there,
the ROI with the arm removed (HSV band, or stereo height: `roi_modes`), then the limbs and
terminals at full resolution in thin bands around the coarse edges (`edges.find`; its numba
kernels and undistortion table are loaded when a detector is built). Per pair: the arm mask of
each camera from the joint state (`armmask`), then both images. Every stage's time is measured
and the stage that found nothing says why (`Diagnostics`).

Output lines are in each camera's UNDISTORTED pixel frame of its own K, signed with the pipe
on their positive side: the plane through that camera's centre is K^T l, in that camera's
frame (`pipevision.camera.back_project_line(l, K @ [I | 0])`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace

import cv2
import numpy as np

from pipevision.camera import CameraModel
from pipevision.errors import ConfigError, ImageError
from pipevision.robot_protocol import RobotLike
from pipevision.stereo import StereoRig
from pipevision.vision.edges.band_search import BandConfig, PredictedLines, band_box, search_bands
from pipevision.vision.edges.find import (
    EdgeConfig,
    Line2D,
    PipeLines,
    find_pipe_lines,
)
from pipevision.vision.edges.profiles import SearchFrame, undistortion_table
from pipevision.vision.edges.profiles import warm_up as _warm_up_edge_kernels
from pipevision.vision.image import roi_modes as modes
from pipevision.vision.image.arm_views import ArmMasks, ArmView, arm_at_roi, as_view
from pipevision.vision.image.armmask import ArmMaskConfig, ArmMasker
from pipevision.vision.image.color import GreyWorldConfig, apply_gains, grey_world_gains
from pipevision.vision.image.roi import RoiConfig, RoiResult, find_roi, roi_from_band
from pipevision.vision.image.shape_roi import ShapeRoiConfig, ShapeRoiFinder


@dataclass(frozen=True)
class Detect2DConfig:
    """Settings of every 2D stage."""

    grey: GreyWorldConfig = field(default_factory=GreyWorldConfig)
    roi: RoiConfig = field(default_factory=RoiConfig)
    edges: EdgeConfig = field(default_factory=EdgeConfig)
    arm: ArmMaskConfig = field(default_factory=ArmMaskConfig)
    shape: ShapeRoiConfig = field(default_factory=ShapeRoiConfig)  # colour-free ROI (roi.mode)
    roi_scale: float = 0.5  # resolution of the grey-world, ROI and mask stages (MARIS: 0.5)

    def __post_init__(self) -> None:
        if not 0.0 < self.roi_scale <= 1.0:
            raise ConfigError(f"roi_scale must be in (0, 1], got {self.roi_scale}")


@dataclass(frozen=True)
class Diagnostics:
    """What each stage did for one image."""

    stage: str  # the last stage that ran: "roi" or "edges" (detection), "track" (tracking)
    reason: str | None  # why nothing was found (None when found)
    gains: np.ndarray  # (3,) grey-world gains (B, G, R)
    n_blobs: int  # ROI candidates
    blob_index: int  # the candidate that gave the lines (-1: none)
    times_ms: dict[str, float]  # per stage wall time [ms]: resize, grey, roi, (shape,) edges
    roi_mode: str = "colour"  # the ROI the lines came from: "colour" or "shape" (stereo height)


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
        _warm_up_kernels()  # the edge stage's lookups, built now rather than on the first image
        undistortion_table(camera, round(self.roi_camera.width / camera.width, 6))
        self._grey_sparse = replace(self.cfg.grey, stride_px=1)
        sh = self.cfg.shape  # the edge test around an achromatic pipe's height ROI
        self.shape_edges = replace(self.cfg.edges, min_chroma=sh.edge_min_chroma,
                                   inner_px=sh.edge_inner_px, rim_onset=sh.edge_rim)  # fmt: skip
        self._gain_index: tuple[np.ndarray, np.ndarray] | None = None
        self.tracked_roi = "colour"  # the ROI ("colour", "shape") of the last lines detected

    def detect(
        self, bgr: np.ndarray, arm_mask: np.ndarray | None = None, band: np.ndarray | None = None
    ) -> Detection2D:
        """Detect the pipe in one raw (distorted) BGR image.

        Args:
            bgr: (H, W, 3) uint8 image of this camera at full resolution.
            arm_mask: optional bool arm mask with its margin, at ROI resolution (preferred,
                `roi_camera`'s size) or at full resolution.
            band: (h, w) uint8 ROI-resolution band of a colour-free ROI (`shape_roi`) used
                instead of the hue band, with the edge stage's `shape.edge_min_chroma`.

        Raises:
            ImageError: the image or mask does not have the camera's size.
        """
        cam, rc = self.camera, self.roi_camera
        bgr = self._check(bgr)
        arm = arm_at_roi(arm_mask, cam, rc)
        times: dict[str, float] = {}
        t0 = time.perf_counter()
        small = bgr
        if (rc.width, rc.height) != (cam.width, cam.height):
            small = cv2.resize(bgr, (rc.width, rc.height), interpolation=cv2.INTER_AREA)
        t1 = time.perf_counter()
        gains = grey_world_gains(small, self.cfg.grey, None if arm is None else ~arm)
        restored = apply_gains(small, gains)
        t2 = time.perf_counter()
        edges, kind = self.cfg.edges, "colour"
        if band is None:
            roi = find_roi(restored, self.cfg.roi, arm)
        else:  # the pipe's own hue where it has one (`learned_band`), else the height's ROI
            own = modes.learned_band(restored, band, self.cfg.shape)
            roi = roi_from_band(band.copy() if own is None else own, self.cfg.roi, arm,
                                what="stereo height ROI")  # fmt: skip
            edges, kind = self.shape_edges if own is None else self.cfg.edges, "shape"
        t3 = time.perf_counter()
        times.update(resize=(t1 - t0) * 1e3, grey=(t2 - t1) * 1e3, roi=(t3 - t2) * 1e3)
        if not roi.found:
            diag = Diagnostics("roi", roi.reason, gains, 0, -1, times, kind)
            return Detection2D(None, roi, diag)
        hulls = [b.hull for b in roi.blobs]
        res = find_pipe_lines(bgr, gains, cam, roi.mask, hulls, arm, edges)
        times["edges"] = (time.perf_counter() - t3) * 1e3
        diag = Diagnostics("edges", res.reason, gains, len(roi.blobs), res.blob_index, times, kind)
        if res.lines is not None:  # tracking follows them in the same kind of ROI
            self.tracked_roi = kind
        return Detection2D(res.lines, roi, diag)

    def track(
        self,
        bgr: np.ndarray,
        arm_mask: np.ndarray | ArmView | None,
        pred: PredictedLines,
        band: BandConfig | None = None,
        gains: np.ndarray | None = None,
    ) -> Detection2D:
        """Search the pipe only near its predicted lines (`pipevision.vision.edges.band_search`).

        Only the bands' bounding box is read: colour restoration, ROI (of the kind the lines
        were detected in, `roi_modes.tracked_roi`) and arm mask; the result's `roi` is the
        box's (placed by `RoiResult.origin`). `gains`: the grey-world gains to apply (those of
        the last full-frame detection: a box full of pipe would bias its own); None: from
        every 8th pixel, the arm left out. `reason` says why the search failed. Raises
        ImageError when the image or mask does not have the camera's size. `arm_mask` may be
        an `ArmView`: only the box's mask is computed (the whole one only when `gains` is None).
        """
        cam, rc, cfg = self.camera, self.roi_camera, self.cfg
        band = band or BandConfig()
        bgr = self._check(bgr)
        view = as_view(arm_mask, cam, rc)
        t0 = time.perf_counter()
        edges = cfg.edges
        reach = max(edges.terminal_search_px, edges.terminal_search_width * 40.0)
        scale = rc.width / cam.width
        box = band_box(pred, cam, (rc.width, rc.height), band, reach)
        times: dict[str, float] = {}
        if box is None:
            empty = np.zeros((rc.height, rc.width), bool)
            times["resize"] = (time.perf_counter() - t0) * 1e3
            roi = RoiResult(empty, empty, (), "prediction leaves the image")
            diag = Diagnostics("track", roi.reason, np.ones(3), 0, -1, times)
            return Detection2D(None, roi, diag)
        x0, y0, x1, y1 = box
        ms = 0.0 if view is None else view.ms
        arm_box = None if view is None else view.box(box)  # its time is the view's, not a stage's
        t0 += 0.0 if view is None else (view.ms - ms) * 1e-3
        f = cam.width / rc.width
        X0, Y0 = int(round(x0 * f)), int(round(y0 * f))
        X1, Y1 = min(int(round(x1 * f)), cam.width), min(int(round(y1 * f)), cam.height)
        crop = bgr[Y0:Y1, X0:X1]
        if (X1 - X0, Y1 - Y0) != (x1 - x0, y1 - y0):
            crop = cv2.resize(crop, (x1 - x0, y1 - y0), interpolation=cv2.INTER_AREA)
        t1 = time.perf_counter()
        if gains is None:
            gains = self._sparse_gains(bgr, None if view is None else view.full())
        gains = np.asarray(gains, float)
        restored = apply_gains(crop, gains)
        t2 = time.perf_counter()
        arm_box = None if arm_box is None else np.ascontiguousarray(arm_box)
        if not modes.roi_box_has(arm_box):
            arm_box = None
        lut_box = undistortion_table(cam, round(scale, 6))[y0:y1, x0:x1]
        kind = "shape" if cfg.roi.mode == "shape" else self.tracked_roi
        roi_box = modes.tracked_roi(restored, cfg.roi, arm_box, pred, lut_box, kind)
        edges = self.shape_edges if kind == "shape" else edges
        shift = np.array([x0, y0])
        blobs = tuple(
            replace(b, hull=(b.hull + shift).astype(np.int32), centroid=b.centroid + shift)
            for b in roi_box.blobs
        )
        # the ROI of the box only (its masks placed at `origin`): nothing else was computed
        size = (rc.width, rc.height)
        roi = RoiResult(roi_box.band, roi_box.mask, blobs, roi_box.reason, (x0, y0), size)
        t3 = time.perf_counter()
        times.update(resize=(t1 - t0) * 1e3, grey=(t2 - t1) * 1e3, roi=(t3 - t2) * 1e3)
        if not roi.found and (kind == "colour" or roi.reason is not None):
            reason = f"ROI test: {roi.reason} in the band box"
            return Detection2D(None, roi, Diagnostics("track", reason, gains, 0, -1, times, kind))
        # the arm matters only where the search looks: no arm in the box, no arm tests (the
        # arm's neighbourhood `arm_near` is only for the detection's blob outlines)
        arm_in_box = None if arm_box is None else self._box_only(arm_box, box, size)
        roi_at = (*roi.origin, *size)  # the box's ROI where it is
        frame = SearchFrame(bgr, gains, cam, scale, roi.mask, arm_in_box, None, roi_at)
        lut = undistortion_table(cam, round(scale, 6))
        res = search_bands(frame, pred, box, lut, edges, band)
        times["edges"] = (time.perf_counter() - t3) * 1e3
        diag = Diagnostics("track", res.reason, gains, len(roi.blobs), res.blob_index, times, kind)
        return Detection2D(res.lines, roi, diag)

    @staticmethod
    def _box_only(
        mask_box: np.ndarray, box: tuple[int, int, int, int], size: tuple[int, int]
    ) -> np.ndarray:
        """A (h, w) ROI-resolution mask: the box's mask there, False elsewhere."""
        out, (x0, y0, x1, y1) = np.zeros((size[1], size[0]), bool), box
        out[y0:y1, x0:x1] = mask_box
        return out

    def _sparse_gains(self, bgr: np.ndarray, arm: np.ndarray | None) -> np.ndarray:
        """Grey-world gains from every 8th full-resolution pixel, the arm left out."""
        step = 8
        sub = bgr[::step, ::step]
        keep = None
        if arm is not None:
            h, w = sub.shape[:2]
            index = self._gain_index
            if index is None or index[0].shape != (h, 1) or index[1].shape != (1, w):
                # The open mesh np.ix_ makes of two index vectors, with its (2,) type kept.
                rows = np.arange(h) * step * arm.shape[0] // bgr.shape[0]
                cols = np.arange(w) * step * arm.shape[1] // bgr.shape[1]
                index = (
                    np.minimum(rows, arm.shape[0] - 1)[:, None],
                    np.minimum(cols, arm.shape[1] - 1)[None, :],
                )
                self._gain_index = index
            keep = ~arm[index]
        return grey_world_gains(sub, self._grey_sparse, keep)

    def _check(self, bgr: np.ndarray) -> np.ndarray:
        cam = self.camera
        bgr = np.asarray(bgr)
        if bgr.shape == (cam.height, cam.width, 4):
            raise ImageError("images must be BGR, this one has 4 channels (BGRA): convert it "
                             "first, cv2.cvtColor(image, cv2.COLOR_BGRA2BGR)")  # fmt: skip
        if bgr.shape != (cam.height, cam.width, 3) or bgr.dtype != np.uint8:
            raise ImageError(
                f"camera {cam.name!r} takes {cam.width}x{cam.height} uint8 BGR images, got "
                f"shape {bgr.shape} {bgr.dtype}; pass the matching calibration"
            )
        return bgr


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
        colour = self.cfg.roi.mode == "colour"  # the stereo height ROI not needed
        self.shape = None if colour else ShapeRoiFinder(rig, self.cfg.roi_scale, self.cfg.shape)
        self._T_cam_camx = (np.eye(4), rig.T_left_right)
        cams = (self.detectors[0].roi_camera, self.detectors[1].roi_camera)
        self._arm_masks = None if self.masker is None else ArmMasks(
            self.masker, cams, self._T_cam_camx, self.cfg.roi_scale)  # fmt: skip

    def arm_masks(
        self, q_arm: np.ndarray, q_fingers: np.ndarray | float | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """(h, w) bool arm masks of the left and right images at ROI resolution.

        The arm is rigid on the vehicle, as are the cameras: the same joint state gives the
        same masks, so the last ones are kept and reused (read-only arrays).
        """
        return self._arm().masks(q_arm, q_fingers)

    def arm_views(
        self, q_arm: np.ndarray, q_fingers: np.ndarray | float | None = None
    ) -> tuple[ArmView, ArmView]:
        """Both images' arm masks (ROI resolution), computed only where asked (`ArmView`).

        A joint state seen on the frame before (the arm still): the whole masks, computed once
        and kept (`arm_masks`); a new one (the arm moving): each mask only in the boxes asked.
        """
        return self._arm().views(q_arm, q_fingers)

    def _arm(self) -> ArmMasks:
        if self._arm_masks is None:
            raise ConfigError("no robot model given: pass robot= to mask the arm")
        return self._arm_masks

    def detect(
        self,
        left: np.ndarray,
        right: np.ndarray,
        q_arm: np.ndarray | None = None,
        q_fingers: np.ndarray | float | None = None,
    ) -> StereoDetection2D:
        """Both raw images' lines (the arm masked when q_arm is given), by `roi_modes`."""
        t0 = time.perf_counter()
        masks: tuple[np.ndarray | None, np.ndarray | None] = (None, None)
        if q_arm is not None and self.masker is not None:
            masks = self.arm_masks(q_arm, q_fingers)
        arm_ms = (time.perf_counter() - t0) * 1e3
        dets: list[Detection2D | None] = [None, None]
        if self.cfg.roi.mode != "shape":
            pairs = zip(self.detectors, (left, right), masks, strict=True)
            dets = [d.detect(img, m) for d, img, m in pairs]
        if self.shape is not None and not all(d is not None and d.found for d in dets):
            dets = modes.colour_free_pass(self.detectors, self.shape.find(left, right), masks, dets,
                                    (left, right))  # fmt: skip
        assert dets[0] is not None and dets[1] is not None
        return StereoDetection2D(dets[0], dets[1], arm_ms, masks)
