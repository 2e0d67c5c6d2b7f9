"""Tracking mode for sequences: predict each image's pipe lines from the last frames.

After a frame whose axis was found, every camera's four lines (upper, lower, two terminals)
feed a line tracker each (`pipevision.vision.edges.line_filters`: alpha-beta or Kalman on
(theta, rho) about the image centre, theta wrapped). The next frame's lines are predicted:

- from the camera's motion when it is known (`StereoFrame.T_world_cam` in this and the last
  frame, from the vehicle's navigation or odometry): the last 3D axis and end moved into the new
  camera frames, imaged as their tangent planes (`pipevision.vision.pose.true_lines`);
- else by the trackers' constant velocity in the image.

The pipeline (`pipevision.vision.pipeline.Pipeline`) then searches only narrow bands around the
prediction (`PipeDetector2D.track`) and falls back to the full-frame detection when the search
fails (the ROI test, too few edge samples, the limb pair test, the prediction leaving the
image), when the axis fails its test, and every `redetect_every` frames (a second pipe).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from pipevision.camera import CameraModel
from pipevision.errors import ConfigError
from pipevision.stereo import StereoRig
from pipevision.transforms import invert_T
from pipevision.vision.edges.band_search import BandConfig, PredictedLines
from pipevision.vision.edges.line_filters import LineTrackerConfig, PipeLinesTracker
from pipevision.vision.edges.types import PipeLines
from pipevision.vision.frame import StereoFrame
from pipevision.vision.image.arm_views import ArmView
from pipevision.vision.image.detect2d import Detection2D, StereoDetection2D, StereoDetector2D
from pipevision.vision.image.roi_modes import colour_free_pass
from pipevision.vision.pose.true_lines import axis_in_camera, true_limb_lines, true_terminal_line


def _line_gates() -> LineTrackerConfig:
    # every accepted frame confirms (the band search is the gate); a miss ends the track
    return LineTrackerConfig(n_confirm=1, max_coast=0, gate_theta_deg=3.0, gate_rho_px=20.0)


@dataclass(frozen=True)
class LineTrackingConfig:
    """The tracking mode of sequences (off for one-shot detection)."""

    enabled: bool = False  # track lines between frames (process-bag, stream, mission: on)
    redetect_every: int = 15  # a full-frame detection every N frames (a second pipe); 0: never
    filter: str = "alpha_beta"  # per-line filter: "alpha_beta" (MARIS) or "kalman"
    use_motion: bool = True  # predict from the camera motion (StereoFrame.T_world_cam) if known
    band: BandConfig = field(default_factory=BandConfig)  # band widths, ROI test, min samples
    lines: LineTrackerConfig = field(default_factory=_line_gates)  # filter gains and gates

    def __post_init__(self) -> None:
        if self.filter not in ("alpha_beta", "kalman"):
            raise ConfigError(
                f"LineTrackingConfig.filter {self.filter!r} unknown; "
                "expected 'alpha_beta' or 'kalman'"
            )
        if self.redetect_every < 0:
            raise ConfigError(
                "LineTrackingConfig.redetect_every must be >= 0 (0: never), "
                f"got {self.redetect_every}"
            )


class ImageLineTrack:
    """The line trackers of one camera, and the last lines they were given.

    Args:
        camera: the full-resolution camera (its principal point is the reference of rho).
        cfg: the tracking settings.
    """

    def __init__(self, camera: CameraModel, cfg: LineTrackingConfig) -> None:
        self.camera = camera
        self.cfg = cfg
        self.reset()

    def reset(self) -> None:
        """Forget every track (the next frame is detected)."""
        ref = (self.camera.cx, self.camera.cy)
        self.trackers = PipeLinesTracker(ref, self.cfg.lines, self.cfg.filter)
        self.last: PipeLines | None = None
        self.hits = 0  # consecutive frames with lines
        self.gains: np.ndarray | None = None  # grey-world gains of the last full-frame detection

    def update(self, lines: PipeLines | None, dt_s: float, gains: np.ndarray | None = None) -> None:
        """Fold in this frame's lines (None: the pipe was not found in this image).

        `gains`: the grey-world gains of a full-frame detection of this frame (kept for the
        tracked frames that follow; None: keep the last ones).
        """
        if lines is None:
            self.reset()
            return
        self.trackers.update(lines, dt_s)
        self.last = lines
        self.hits += 1
        if gains is not None:
            self.gains = np.asarray(gains, float)

    def predict(self, dt_s: float, motion: PredictedLines | None = None) -> PredictedLines | None:
        """The lines expected dt_s [s] after the last update (None: nothing to track).

        `motion` (from the camera's motion) replaces the constant-velocity prediction.
        """
        if self.last is None:
            return None
        if motion is not None:
            return motion
        p = self.trackers.predict(dt_s)
        up, lo = p["upper"], p["lower"]
        if up is None or lo is None:
            return None
        terms = tuple(t for t in (p["end_a"], p["end_b"]) if t is not None)
        band = self.cfg.band
        width = band.band_px if self.hits >= 2 else band.first_band_px
        return PredictedLines((up, lo), terms, self.extent(), width)

    def extent(self) -> np.ndarray:
        """(4, 2) the last limbs' endpoints [px] (undistorted)."""
        assert self.last is not None
        return np.vstack([self.last.upper.endpoints, self.last.lower.endpoints])


def motion_prediction(
    track: ImageLineTrack,
    T_camx_cam: np.ndarray,
    T_cam1_cam0: np.ndarray,
    axis_point_cam0: np.ndarray,
    axis_dir_cam0: np.ndarray,
    radius_m: float,
    end_cam0: tuple[np.ndarray, np.ndarray] | None = None,
) -> PredictedLines | None:
    """The lines of one camera after a known camera motion, from the last 3D axis and end.

    Args:
        track: that camera's tracks (for the last extent, moved with the lines).
        T_camx_cam: (4, 4) `cam` in that camera's frame (identity for the left camera).
        T_cam1_cam0: (4, 4) the last frame's `cam` in this frame's `cam` (odometry).
        axis_point_cam0: (3,) a point on the last axis, last `cam` [m].
        axis_dir_cam0: (3,) its unit direction.
        radius_m: the pipe radius [m].
        end_cam0: (end point (3,) [m], unit direction into the pipe (3,)) of the seen end.

    Returns:
        The predicted lines, or None (no last lines, or the camera inside the cylinder).
    """
    if track.last is None:
        return None
    T = T_camx_cam @ T_cam1_cam0
    p, d = axis_in_camera(T, axis_point_cam0, axis_dir_cam0)
    K = track.camera.K
    try:
        up, lo = true_limb_lines(K, p, d, radius_m)
    except ValueError:
        return None
    terms: tuple[np.ndarray, ...] = ()
    if end_cam0 is not None:
        e, into = axis_in_camera(T, *end_cam0)  # the point moved, the direction rotated
        if e[2] > 0.05:
            try:
                terms = (true_terminal_line(K, e, -into, radius_m),)
            except ValueError:
                terms = ()
    # the last extent moved by the image motion of the limbs' middle
    T0 = T_camx_cam
    p0, d0 = axis_in_camera(T0, axis_point_cam0, axis_dir_cam0)
    shift = _image_of(K, p) - _image_of(K, p0)
    return PredictedLines((up, lo), terms, track.extent() + shift, track.cfg.band.band_px)


def _image_of(K: np.ndarray, X: np.ndarray) -> np.ndarray:
    x = K @ X
    return x[:2] / max(float(x[2]), 1e-6)


def camera_motion(
    T_world_cam0: np.ndarray | None, T_world_cam1: np.ndarray | None
) -> np.ndarray | None:
    """(4, 4) T_cam1_cam0 from two poses of `cam` in a fixed frame, or None if one is unknown."""
    if T_world_cam0 is None or T_world_cam1 is None:
        return None
    return invert_T(np.asarray(T_world_cam1, float)) @ np.asarray(T_world_cam0, float)


class SequenceTracker:
    """The tracking mode's state over a sequence: both cameras' tracks and the last 3D result.

    Args:
        rig: the full-resolution stereo rig.
        cfg: the tracking settings.
        radius_m: the pipe radius [m] (the motion prediction images the cylinder).
    """

    def __init__(self, rig: StereoRig, cfg: LineTrackingConfig, radius_m: float) -> None:
        self.cfg = cfg
        self.radius_m = radius_m
        self.tracks = (ImageLineTrack(rig.left, cfg), ImageLineTrack(rig.right, cfg))
        self.T_camx_cam = (np.eye(4), np.asarray(rig.T_right_left, float))
        self.since_detect = 0  # frames since the last full-frame detection
        self._stamp_ns: int | None = None
        self._T_world_cam: np.ndarray | None = None
        self._axis: tuple[np.ndarray, np.ndarray] | None = None
        self._end: tuple[np.ndarray, np.ndarray] | None = None

    def dt_s(self, stamp_ns: int) -> float:
        """Time since the last frame [s] (1 when the stamps do not advance)."""
        if self._stamp_ns is None or stamp_ns <= self._stamp_ns:
            return 1.0
        return (stamp_ns - self._stamp_ns) * 1e-9

    def predictions(self, frame: StereoFrame) -> tuple[PredictedLines, PredictedLines] | str:
        """Both images' predicted lines, or why the frame must be detected in full."""
        if any(t.last is None for t in self.tracks):
            return "no track"
        every = self.cfg.redetect_every
        if every and self.since_detect + 1 >= every:
            return f"re-detection (every {every} frames)"
        dt = self.dt_s(frame.stamp_ns)
        T_10 = camera_motion(self._T_world_cam, frame.T_world_cam) if self.cfg.use_motion else None
        out = []
        for track, T_xc in zip(self.tracks, self.T_camx_cam, strict=True):
            motion = None
            if T_10 is not None and self._axis is not None:
                motion = motion_prediction(track, T_xc, T_10, *self._axis, self.radius_m, self._end)
            pred = track.predict(dt, motion)
            if pred is None:
                return "no track"
            out.append(pred)
        return out[0], out[1]

    def detect2d(
        self, detector: StereoDetector2D, frame: StereoFrame
    ) -> tuple[StereoDetection2D, str, str | None]:
        """Both images' lines: tracked where that works, else detected in full.

        Returns:
            (the 2D detections, mode "track" (both images tracked) or "detect", the reason a
            full-frame detection ran, or None).
        """
        preds = self.predictions(frame)
        if isinstance(preds, str):
            return detector.detect(frame.left, frame.right, frame.q_arm), "detect", preds
        views: tuple[ArmView | None, ArmView | None] = (None, None)
        if frame.q_arm is not None and detector.masker is not None:
            views = detector.arm_views(frame.q_arm)  # each mask computed where it is needed
        out: list[Detection2D] = []
        why = []
        for side, img, det, view, pred, track in zip(
            ("left", "right"), (frame.left, frame.right), detector.detectors, views, preds,
            self.tracks, strict=True,
        ):  # fmt: skip
            d = det.track(img, view, pred, self.cfg.band, track.gains)
            if not d.found:
                why.append(f"{side}: {d.diagnostics.reason}")
                d = det.detect(img, None if view is None else view.full())
            out.append(d)
        if detector.shape is not None and not all(d.found for d in out):  # roi.mode auto
            sh = detector.shape.find(frame.left, frame.right)
            pair = (frame.left, frame.right)
            full = (_full(views[0]), _full(views[1]))
            out = [d for d in colour_free_pass(detector.detectors, sh, full, list(out), pair) if d]
        masks = (_used(views[0]), _used(views[1]))  # the masks computed (boxes or whole)
        arm_ms = sum(0.0 if v is None else v.ms for v in views)
        s2d = StereoDetection2D(out[0], out[1], arm_ms, masks)
        return s2d, ("detect" if why else "track"), ("; ".join(why) or None)

    def update(
        self,
        frame: StereoFrame,
        s2d: StereoDetection2D | None,
        axis: tuple[np.ndarray, np.ndarray] | None,
        end: tuple[np.ndarray, np.ndarray] | None,
        mode: str,
    ) -> None:
        """Fold in this frame's result (no axis: every track is dropped)."""
        dt = self.dt_s(frame.stamp_ns)
        self.since_detect = self.since_detect + 1 if mode == "track" else 0
        if axis is None or s2d is None:
            for t in self.tracks:
                t.reset()
            self._axis = self._end = None
        else:
            for track, d in zip(self.tracks, (s2d.left, s2d.right), strict=True):
                full = d.diagnostics.stage != "track"  # whole-image gains: kept for tracking
                track.update(d.lines, dt, d.diagnostics.gains if full else None)
            self._axis, self._end = axis, end
        self._stamp_ns = frame.stamp_ns
        self._T_world_cam = frame.T_world_cam


def _full(view: ArmView | None) -> np.ndarray | None:
    return None if view is None else view.full()


def _used(view: ArmView | None) -> np.ndarray | None:
    return None if view is None else view.used
