"""What the mission sees of the pipe: the `Perception` interface and its two implementations.

A perception turns one rendered stereo pair into a `PipeMeasurement` in the LEFT camera frame
`cam`: the axis (point, unit direction, covariance), the seen end and `T_cam_pipe` when an end
is seen, or `valid=False` with the reason. `PipelinePerception` runs the vision pipeline
(`pipevision.vision.pipeline.Pipeline`) on the images. `TruthPerception` reads the renderer's truth
and degrades it the way the images do:

- detection needs the pipe to be visible as a colour region in both images: the pixels of the
  pipe's true mask (so the arm occludes it and the image border cuts it) that pass a colour ROI
  on the rendered image (MARIS' minimum saturation 63 and value 30 on OpenCV's HSV_FULL scale,
  the hue band widened to the renderer's yellow). Turbid water washes the colour out, so the
  detection probability ramps down with the fraction of the mask that passes; on top of that a
  small fraction of frames is missed at random;
- an end is seen only when its centre projects inside both images, away from the border, onto
  unoccluded pipe pixels;
- noise: lateral sigma z sigma_px / fx, depth sigma z^2 sqrt(2) sigma_px / (fx b) (stereo),
  the end's position along the axis z sigma_end_px / fx, a direction error, all grown as the
  colour fraction falls, plus a per-trial bias (calibration error) drawn once from the seed.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol

import cv2
import numpy as np

from pipevision.errors import ConfigError
from pipevision.pipe_spec import PIPE_RADIUS_M
from pipevision.sim.render.renderer import RenderedPair
from pipevision.stereo import StereoRig
from pipevision.transforms import frame_from_axis_and_gravity, make_T
from pipevision.vision.detection import Detection

if TYPE_CHECKING:
    from pipevision.vision.pipeline import PipelineConfig


@dataclass(frozen=True)
class PipeMeasurement:
    """One stereo pair's pipe measurement in `cam` (axis fields None when not valid)."""

    t_s: float  # time of the pair [s]
    valid: bool  # an axis was measured
    axis_point: np.ndarray | None = None  # (3,) a point on the axis [m]
    axis_dir: np.ndarray | None = None  # (3,) unit axis direction
    cov_axis: np.ndarray | None = None  # (6, 6) covariance of [axis_point; axis_dir]
    end_point: np.ndarray | None = None  # (3,) centre of the seen end cap [m], or None
    sigma_end_m: float = 0.0  # standard deviation of end_point along the axis [m]
    T_cam_pipe: np.ndarray | None = None  # (4, 4) mid-pipe frame (x into the pipe), or None
    reason: str = ""  # why it is not valid, or notes


class Perception(Protocol):
    """Anything that measures the pipe in a rendered stereo pair."""

    @property
    def last_detection(self) -> Detection | None:
        """The pipeline's `Detection` of the last pair (for the recording), None without one."""
        ...

    def measure(
        self,
        pair: RenderedPair,
        t_s: float,
        q_arm: np.ndarray,
        gravity_cam: np.ndarray,
        T_world_cam: np.ndarray | None = None,
    ) -> PipeMeasurement:
        """Measure the pipe with the robot's own q_arm (7,) [rad], gravity_cam (3,), T_world_cam.

        `T_world_cam` (4, 4) is the left camera's pose from the navigation, or None.
        """
        ...


@dataclass(frozen=True)
class TruthPerceptionConfig:
    """Visibility and noise model of `TruthPerception` (at the rendered resolution)."""

    hue_full: tuple[int, int] = (15, 60)  # colour ROI hue band, HSV_FULL scale (0-255)
    min_saturation: int = 63  # MARIS' ROI minimum saturation (0-255)
    min_value: int = 30  # MARIS' ROI minimum value (0-255)
    visible_fraction: tuple[float, float] = (0.15, 0.5)  # detection ramps up between these
    min_area_fraction: float = 1e-3  # fewest ROI pixels, as a fraction of the image
    miss_prob: float = 0.05  # frames missed even when clearly visible
    sigma_px: float = 0.25  # contour line accuracy (a fit over a long edge) [px]
    sigma_end_px: float = 2.0  # end (terminal) accuracy along the axis [px]
    sigma_dir_rad: float = 0.01  # axis direction error [rad]
    bias_m: float = 0.005  # per-trial position bias, per axis (calibration) [m]
    bias_rad: float = 0.005  # per-trial direction bias [rad]
    border_fraction: float = 0.03  # an end this close to the image border is cut


def nominal_cov(
    p_cam: np.ndarray, fx: float, baseline_m: float, sigma_px: float, sigma_dir_rad: float
) -> np.ndarray:
    """(6, 6) covariance of a stereo axis measurement [point; direction] at p_cam (3,) [m]."""
    z = max(float(p_cam[2]), 0.1)
    lat, dep = z * sigma_px / fx, z * z * np.sqrt(2.0) * sigma_px / (fx * baseline_m)
    cov = np.zeros((6, 6))
    cov[:3, :3] = np.diag([lat**2, lat**2, dep**2])
    cov[3:, 3:] = sigma_dir_rad**2 * np.eye(3)
    return cov


def _roi_fraction(bgr: np.ndarray, mask: np.ndarray, cfg: TruthPerceptionConfig) -> tuple:
    """(fraction of mask pixels passing the colour ROI, their number)."""
    n = int(mask.sum())
    if n == 0:
        return 0.0, 0
    hsv = cv2.cvtColor(bgr, cv2.COLOR_BGR2HSV_FULL)[mask]
    lo, hi = cfg.hue_full
    ok = (hsv[:, 0] >= lo) & (hsv[:, 0] <= hi) & (hsv[:, 1] >= cfg.min_saturation)
    ok &= hsv[:, 2] >= cfg.min_value
    k = int(ok.sum())
    return k / n, k


def _end_seen(pair: RenderedPair, end_cam: np.ndarray, border: float) -> bool:
    """Whether an end centre (3,) in `cam` projects onto unoccluded pipe in both images."""
    T_right_cam = np.linalg.inv(pair.truth.T_cam_right)
    for cam, labels, p in (
        (pair.rig.left, pair.truth.left.labels, end_cam),
        (
            pair.rig.right,
            pair.truth.right.labels,
            T_right_cam[:3, :3] @ end_cam + T_right_cam[:3, 3],
        ),
    ):
        if p[2] <= 0.05:
            return False
        uv = cam.project(p.reshape(1, 3))[0]
        m = border * cam.width
        if not (
            np.all(np.isfinite(uv)) and m <= uv[0] < cam.width - m and m <= uv[1] < cam.height - m
        ):
            return False
        u, v = int(uv[0]), int(uv[1])
        if not np.any(labels[max(v - 1, 0) : v + 2, max(u - 1, 0) : u + 2] >= 10):
            return False
    return True


def _small_rotation(rng: np.random.Generator, sigma: float) -> np.ndarray:
    w = rng.normal(0.0, sigma, 3)
    return np.asarray(cv2.Rodrigues(w)[0])


class TruthPerception:
    """The renderer's truth, degraded by visibility, occlusion, noise, misses and a bias."""

    def __init__(self, seed: int = 0, config: TruthPerceptionConfig | None = None) -> None:
        self.config = c = config if config is not None else TruthPerceptionConfig()
        self._rng = np.random.default_rng(np.random.SeedSequence([seed, 77]))
        self._bias_p = self._rng.normal(0.0, c.bias_m, 3)
        self._bias_R = _small_rotation(self._rng, c.bias_rad)
        self.last_detection: Detection | None = None  # no pipeline runs

    def measure(
        self,
        pair: RenderedPair,
        t_s: float,
        q_arm: np.ndarray,
        gravity_cam: np.ndarray,
        T_world_cam: np.ndarray | None = None,
    ) -> PipeMeasurement:
        """Measure pipe 0 of the pair's truth (q_arm, gravity_cam, T_world_cam not needed)."""
        c, rng, truth = self.config, self._rng, pair.truth
        if not truth.pipes:
            return PipeMeasurement(t_s, False, reason="no pipe in the scene")
        pipe = truth.pipes[0]
        fl, nl = _roi_fraction(pair.left, truth.left.pipe_mask(0), c)
        fr, nr = _roi_fraction(pair.right, truth.right.pipe_mask(0), c)
        frac, n_roi = min(fl, fr), min(nl, nr)
        area = pair.rig.left.width * pair.rig.left.height
        if n_roi < c.min_area_fraction * area:
            return PipeMeasurement(t_s, False, reason=f"colour ROI {n_roi} px: pipe not visible")
        lo, hi = c.visible_fraction
        p_detect = float(np.clip((frac - lo) / (hi - lo), 0.0, 1.0)) * (1.0 - c.miss_prob)
        if rng.random() >= p_detect:
            return PipeMeasurement(t_s, False, reason=f"missed (colour fraction {frac:.2f})")
        quality = float(np.clip(frac, 0.3, 1.0))
        fx = float(pair.rig.left.fx)
        baseline = float(np.linalg.norm(truth.T_cam_right[:3, 3]))
        s_px, s_dir = c.sigma_px / quality, c.sigma_dir_rad / quality
        R = _small_rotation(rng, s_dir) @ self._bias_R
        d = R @ pipe.axis_dir
        cov = nominal_cov(pipe.axis_point, fx, baseline, s_px, s_dir)
        noise = rng.multivariate_normal(np.zeros(3), cov[:3, :3]) + self._bias_p
        point = pipe.axis_point + noise
        ends = [e for e in pipe.end_points if _end_seen(pair, e, c.border_fraction)]
        if not ends:
            return PipeMeasurement(t_s, True, point, d, cov, reason="axis only (no end seen)")
        end = min(ends, key=lambda e: float(np.linalg.norm(e)))  # the nearer one, if both
        z = max(float(end[2]), 0.1)
        sigma_end = z * c.sigma_end_px / (fx * quality)
        into = d if (pipe.axis_point - end) @ d > 0 else -d
        end_m = end + noise + rng.normal(0.0, sigma_end) * into
        centre = end_m + 0.5 * pipe.length * into
        T = make_T(frame_from_axis_and_gravity(into, truth.gravity_cam), centre)
        return PipeMeasurement(t_s, True, point, d, cov, end_m, sigma_end, T)


class PipelinePerception:
    """The vision pipeline (`pipevision.vision.pipeline.Pipeline`) run on the rendered images.

    The default config tracks the edge lines between pairs (`pipevision.vision.line_tracking`),
    with the camera's motion from the mission's navigation (`T_world_cam` of `measure`).
    """

    def __init__(
        self, rig: StereoRig, config: PipelineConfig | None = None, radius_m: float = PIPE_RADIUS_M
    ) -> None:
        try:
            from pipevision.vision.pipeline import Pipeline
        except ImportError as err:
            raise ConfigError(
                "perception 'pipeline' needs pipevision.vision.pipeline.Pipeline, which is not "
                "available in this checkout; use perception 'truth' (--perception truth)"
            ) from err
        if config is None:
            from pipevision.vision.line_tracking import LineTrackingConfig
            from pipevision.vision.pipeline import PipelineConfig

            config = PipelineConfig(
                radius_m=radius_m, line_tracking=LineTrackingConfig(enabled=True)
            )
        self.rig = rig
        self._pipeline = Pipeline.from_calib(rig, config)
        self._seq = 0
        self.last_detection: Detection | None = None  # of the last pair (masks, lines)

    def measure(
        self,
        pair: RenderedPair,
        t_s: float,
        q_arm: np.ndarray,
        gravity_cam: np.ndarray,
        T_world_cam: np.ndarray | None = None,
    ) -> PipeMeasurement:
        """Run the pipeline on the pair; its `Detection` becomes the measurement.

        `T_world_cam` (4, 4): the left camera's pose from the navigation (the tracking mode
        predicts the lines from its motion).
        """
        from pipevision.vision.frame import StereoFrame

        frame = StereoFrame(
            pair.left,
            pair.right,
            int(round(t_s * 1e9)),
            q_arm=q_arm,
            gravity_cam=gravity_cam,
            seq=self._seq,
            source="render",
            T_world_cam=T_world_cam,
        )
        self._seq += 1
        self.last_detection = det = self._pipeline.process(frame)
        return measurement_from_detection(det, t_s, self.rig)


def measurement_from_detection(det: Detection, t_s: float, rig: StereoRig) -> PipeMeasurement:
    """A `PipeMeasurement` from the pipeline's `Detection` (frame `cam`), as it is in one process.

    The same measurement as `measurement_from_json(det.to_json(), ...)` (a pose message's);
    only the reason of a miss is worded from the fields.
    """
    if det.axis is None or det.axis_point is None:
        why = f"not detected: {det.failed_stage} stage, {det.reason}"
        return PipeMeasurement(t_s, False, reason=why[:200])
    direction = det.axis.direction if det.end is None else det.end.direction
    end = None if det.end is None else det.end.point
    return _measurement(t_s, det.axis_point, direction, det.cov_axis, end, det.T_cam_pipe, rig)


def measurement_from_json(doc: dict[str, Any], t_s: float, rig: StereoRig) -> PipeMeasurement:
    """A `PipeMeasurement` from a `pipevision detect --json` object (frame `cam`).

    The covariance is the object's `cov_axis` (6, 6) when it has one, else `nominal_cov`.
    """
    if not doc.get("detected") or doc.get("axis_point") is None:
        diag = doc.get("diagnostics")
        return PipeMeasurement(t_s, False, reason=f"not detected: {diag}"[:200])
    end, T = doc.get("end_point"), doc.get("T_cam_pipe")
    return _measurement(
        t_s,
        np.asarray(doc["axis_point"], float),
        np.asarray(doc["axis_dir"], float),
        doc.get("cov_axis"),
        None if end is None else np.asarray(end, float),
        None if T is None else np.asarray(T, float),
        rig,
    )


def _measurement(
    t_s: float,
    p: np.ndarray,
    d: np.ndarray,
    cov: object,
    end: np.ndarray | None,
    T: np.ndarray | None,
    rig: StereoRig,
) -> PipeMeasurement:
    """The valid measurement of axis point `p` (3,), direction `d` (3,), end (3,), T (4, 4)."""
    p, d = np.array(p, float), np.asarray(d, float)  # copies: the detection's stay its own
    d = d / np.linalg.norm(d)
    baseline = float(np.linalg.norm(rig.T_right_left[:3, 3]))
    cov_axis = (
        np.asarray(cov, float).reshape(6, 6)
        if cov is not None
        else nominal_cov(p, float(rig.left.fx), baseline, 0.5, 0.01)
    )
    if T is None:
        end = None  # without the pipe frame the end's side of the axis is not known
    end, T = (None if a is None else np.array(a, float) for a in (end, T))
    sigma_end = 0.0 if end is None else max(float(end[2]), 0.1) * 2.0 / float(rig.left.fx)
    return PipeMeasurement(t_s, True, p, d, cov_axis, end, sigma_end, T)
