"""The pipeline's result for one stereo pair: `Detection`, and its JSON (`detect --json`).

The JSON object (`Detection.to_json()`) is what `pipevision detect --json`, the rows of
process-bag and the stream's messages carry: the pose and its covariance, the axis, the end,
and the diagnostics (which stage failed and why, the mode, the per-stage times).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from pipevision.vision.image.detect2d import Detection2D, StereoDetection2D
from pipevision.vision.pose.cylinder import Axis
from pipevision.vision.pose.pipe_frame import EndPoint, PipeFrames
from pipevision.vision.pose.pose_tracking import TrackState


@dataclass(frozen=True)
class Detection:
    """Everything the pipeline found in one stereo frame (poses in `cam`)."""

    stamp_ns: int
    seq: int
    stereo2d: StereoDetection2D  # both images' lines, ROIs and diagnostics
    axis: Axis | None  # the fitted axis, or None
    end: EndPoint | None  # the seen terminal on the axis, or None
    frames: PipeFrames | None  # `end`, `pipe`, `grasp` poses (None when no axis)
    axis_point: np.ndarray | None  # (3,) mid-pipe when an end is seen, else the seen middle
    track: TrackState | None  # the end tracker's state, when tracking
    failed_stage: str | None  # "left", "right", "axis", ... or None when the axis was found
    reason: str | None  # why it failed
    times_ms: dict[str, float]  # wall time per stage [ms]
    radius: float  # the radius used [m]
    covariance: np.ndarray | None = None  # (6, 6) of T_cam_pipe: [position; rotation] in `cam`
    mode: str = "detect"  # "track" (both images searched near the prediction) or "detect"
    mode_note: str | None = None  # why a sequence fell back to the full-frame detection
    camera_model: str = "pinhole"  # "pinhole", or "flat_port" (housing.yaml: rays, not planes)
    # what is observable without gravity (pose.observable): (6, 6) of [axis_point; axis_dir],
    # (5, 5) / (4, 4) (no end) in observable_basis (2, 3), all in `cam`
    cov_axis: np.ndarray | None = None
    cov_observable: np.ndarray | None = None
    observable_basis: np.ndarray | None = None

    @property
    def detected(self) -> bool:
        """True when the pipe's axis was found."""
        return self.axis is not None

    @property
    def T_cam_pipe(self) -> np.ndarray | None:
        """(4, 4) `pipe` pose in `cam`, or None (no end, or no gravity)."""
        return None if self.frames is None else self.frames.T_cam_pipe

    def to_json(self) -> dict[str, Any]:
        """The object `pipevision detect --json` prints (DESIGN.md section 2)."""

        def vec(a: np.ndarray | None) -> list[Any] | None:
            return None if a is None else np.asarray(a, float).tolist()

        ax, end = self.axis, self.end
        direction = None if ax is None else (ax.direction if end is None else end.direction)
        return {
            "detected": self.detected,
            "stamp_ns": self.stamp_ns,
            "seq": self.seq,
            "frame_id": "cam",
            "axis_point": vec(self.axis_point),
            "axis_dir": vec(direction),
            "end_point": None if end is None else vec(end.point),
            "T_cam_pipe": vec(self.T_cam_pipe),
            "covariance": vec(self.covariance),
            "cov_axis": vec(self.cov_axis),
            "cov_observable": vec(self.cov_observable),
            "observable_basis": vec(self.observable_basis),
            "radius": self.radius,
            "diagnostics": self._diagnostics(),
        }

    def _diagnostics(self) -> dict[str, Any]:
        def image(d: Detection2D) -> dict[str, Any]:
            g = d.diagnostics
            out: dict[str, Any] = {"found": d.found, "stage": g.stage, "reason": g.reason}
            out["blobs"] = g.n_blobs
            if d.lines is not None:
                out["line_rms_px"] = [d.lines.upper.rms_px, d.lines.lower.rms_px]
                out["terminals"] = len(d.lines.terminals)
            return out

        diag: dict[str, Any] = {
            "mode": self.mode,
            "failed_stage": self.failed_stage,
            "reason": self.reason,
            "camera_model": self.camera_model,
            "left": image(self.stereo2d.left),
            "right": image(self.stereo2d.right),
            "times_ms": {k: round(v, 3) for k, v in self.times_ms.items()},
        }
        if self.mode_note is not None:
            diag["fallback"] = self.mode_note
        if self.axis is not None:
            a = self.axis
            diag["axis"] = {
                "cameras": a.cameras_used,
                "planes": a.n_planes,
                "rms_m": a.rms_m,
                "radius_fit": a.radius_fit,
                "radius_axis": a.radius,  # the radius the axis is at (the pool, `pool_radius`)
                "radius_note": a.radius_note,
                "point_sigma_m": np.sqrt(np.diag(a.cov_point)).tolist(),
            }
        if self.end is not None:
            diag["end"] = {"sigma_along_m": self.end.sigma_along}
        if self.frames is not None:
            diag["frames"] = self.frames.reason
        if self.track is not None:
            t = self.track
            diag["track"] = {
                "valid": t.valid,
                "event": t.event,
                "position": np.asarray(t.position).tolist(),
                "direction": np.asarray(t.direction).tolist(),
            }
        return diag
