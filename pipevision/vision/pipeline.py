"""The vision pipeline: a stereo frame in, the pipe's axis, end and pose in `cam` out.

Stages (each timed, each saying why it found nothing): the arm reprojected into both images,
the 2D lines per image (`detect2d`), the tangent planes of both cameras' limbs moved into `cam`
and the axis fitted with the known radius (`cylinder`; one camera's two limbs suffice), the
terminal planes crossed with the axis (`pipe_frame`), the gravity-aligned frames, and optionally
the end-pose tracker (`pose_tracking`).
"""

from __future__ import annotations

import time
from dataclasses import replace
from pathlib import Path
from typing import Any, Literal

import numpy as np

from pipevision.errors import ArgumentError, ImageError
from pipevision.housing import RefractiveRig
from pipevision.robot_protocol import RobotLike
from pipevision.stereo import StereoRig
from pipevision.transforms import check_T
from pipevision.vision.detection import Detection
from pipevision.vision.edges.types import Line2D
from pipevision.vision.frame import StereoFrame
from pipevision.vision.image.detect2d import StereoDetection2D, StereoDetector2D
from pipevision.vision.limb_repair import needs_repair, repair_limbs
from pipevision.vision.line_tracking import SequenceTracker
from pipevision.vision.pipeline_config import PipelineConfig
from pipevision.vision.pose.cylinder import Axis, fit_axis
from pipevision.vision.pose.line_plane import CameraPlanes, line_plane
from pipevision.vision.pose.observable import axis_point_covariance, observable_covariance
from pipevision.vision.pose.pipe_frame import (
    EndPoint,
    along_axis,
    end_point,
    fuse_crossings,
    pose_covariance,
)
from pipevision.vision.pose.pipe_frame import pipe_frames as make_pipe_frames
from pipevision.vision.pose.plane_noise import LineNoise, line_noise_of, noise_params
from pipevision.vision.pose.pose_tracking import EndPoseTracker, TrackState
from pipevision.vision.pose.radius_nuisance import (
    covariance_at,
    pooled,
    radius_measured,
    refit_from,
    with_radius_uncertainty,
)
from pipevision.vision.pose.radius_nuisance import radius_sigma_of as _sigma_r
from pipevision.vision.pose.refractive import (
    PortGeometry,
    axis_from_rays,
    terminal_plane_from_rays,
)


class Pipeline:
    """The vision pipeline for one stereo rig.

    Args:
        rig: the full-resolution stereo calibration.
        cfg: settings (default `PipelineConfig()`).
        robot: a `RobotModel` for the arm masks (None: the packaged model; False: no masking).
        T_base_cam: (4, 4) left camera in the arm base (None: the robot model's).
        housing: flat ports (`housing.yaml`): `rig` is then their in-water pinhole
            approximation, which the 2D stages use, and the axis and the end are fitted to the
            edge points' exact water rays (`pose.refractive`). None: pinhole cameras.
    """

    def __init__(
        self,
        rig: StereoRig,
        cfg: PipelineConfig | None = None,
        robot: RobotLike | Literal[False] | None = None,
        T_base_cam: np.ndarray | None = None,
        housing: RefractiveRig | None = None,
    ) -> None:
        if not isinstance(rig, StereoRig):
            raise ArgumentError(
                f"Pipeline: rig must be a StereoRig (load_stereo(DIR)), got {type(rig).__name__}"
            )
        if cfg is not None and not isinstance(cfg, PipelineConfig):
            raise ArgumentError(
                "Pipeline: cfg must be a PipelineConfig (load_pipeline_config(FILE)), got "
                f"{type(cfg).__name__}"
            )
        self.rig = rig
        self.ports = None if housing is None else PortGeometry(rig, housing)
        self.cfg = cfg or PipelineConfig()
        if robot is None:
            from pipevision.robot import RobotModel

            robot = RobotModel.load()
        self.detector = StereoDetector2D(rig, robot or None, self.cfg.detect2d, T_base_cam)
        self.T_cam_right = check_T(rig.T_left_right, "rig.T_left_right")
        self._cams = (CameraPlanes(rig.left.K), CameraPlanes(rig.right.K, self.T_cam_right))
        self._params0 = self._noise_params()  # (no measured bias: every line, every frame)
        self.pose_tracker = EndPoseTracker(self.cfg.pose_tracker) if self.cfg.track_pose else None
        tc = self.cfg.line_tracking
        self.sequence = SequenceTracker(rig, tc, self.cfg.radius_m) if tc.enabled else None
        self._last_stamp_ns: int | None = None
        self._radius_pool = self.cfg.radius_m  # the last detection's axis radius

    @classmethod
    def from_calib(
        cls, calib: str | Path | StereoRig, cfg: PipelineConfig | None = None, **kwargs: Any
    ) -> Pipeline:
        """A pipeline from a calibration folder (left.yaml/right.yaml or camchain.yaml).

        A `system_extrinsics.yaml` in the folder (`pipevision calibrate system`) gives the
        camera pose in the arm base; without it the robot model's is used. A `housing.yaml`
        (flat ports) switches the pose stage to the refractive model.
        """
        from pipevision.calib_files import find_system_extrinsics, load_stereo
        from pipevision.calib_files.housing import check_matches, find_housing

        if isinstance(calib, StereoRig):
            return cls(calib, cfg, **kwargs)
        rig = load_stereo(calib)
        housing = find_housing(calib)
        if housing is not None and "housing" not in kwargs:
            check_matches(housing, rig.left.width, rig.left.height, str(calib))
            kwargs["housing"] = housing
        system = find_system_extrinsics(calib)
        if "T_base_cam" not in kwargs and system is not None:
            kwargs["T_base_cam"] = system.T_base_cam
        return cls(rig, cfg, **kwargs)

    def process(self, frame: StereoFrame) -> Detection:
        """Run every stage on one stereo frame.

        Raises:
            ArgumentError: `frame` is not a StereoFrame.
            ImageError: the images do not have the calibration's size.
        """
        if not isinstance(frame, StereoFrame):
            raise ArgumentError(
                f"process takes a StereoFrame (StereoFrame(left, right, stamp_ns)), got "
                f"{type(frame).__name__}"
            )
        w, h = self.rig.left.width, self.rig.left.height
        if frame.size != (w, h):
            raise ImageError(
                f"calibration is for {w}x{h} images, got {frame.size[0]}x{frame.size[1]}; "
                "pass the matching calibration folder"
            )
        times: dict[str, float] = {}
        t0 = time.perf_counter()
        mode, note = "detect", None
        if self.sequence is None:
            s2d = self.detector.detect(frame.left, frame.right, frame.q_arm)
        else:
            s2d, mode, note = self.sequence.detect2d(self.detector, frame)
        t1 = time.perf_counter()
        if mode == "track":
            axis, failed, reason = self._axis(s2d, refit_radius=False)
        else:
            s2d, axis, failed, reason = self._axis_or_repair(frame, s2d)
        if mode == "track" and axis is None:  # the tracked lines fail the axis test
            times["fallback"] = (time.perf_counter() - t0) * 1e3
            mode, note = "detect", f"axis: {reason}"
            t_f = time.perf_counter()
            s2d = self.detector.detect(frame.left, frame.right, frame.q_arm)
            t1 = time.perf_counter()
            times["fallback"] += (t1 - t_f) * 1e3
            s2d, axis, failed, reason = self._axis_or_repair(frame, s2d)
        times["arm_mask"] = s2d.arm_mask_ms
        for side, d in (("left", s2d.left), ("right", s2d.right)):
            for stage, ms in d.diagnostics.times_ms.items():
                times[f"{side}_{stage}"] = ms
        if axis is not None and self.ports is not None:
            axis, failed, reason = self._axis_rays(s2d, axis)
        t2 = time.perf_counter()
        times["axis"] = (t2 - t1) * 1e3
        end = None if axis is None else self._end(axis, s2d)
        frames = point = cov = None
        if axis is not None:
            fc = self.cfg.frames
            frames = make_pipe_frames(axis, end, frame.gravity_cam, fc.length_m, fc.T_pipe_grasp,
                                      min_gravity_angle_rad=fc.min_gravity_angle_rad)  # fmt: skip
            point = self._axis_point(axis, end, s2d)
            if mode != "track" and self.ports is None:  # (tracked frames fit at it)
                self._radius_pool = axis.radius
        if axis is not None and end is not None and frames is not None:
            if frames.T_cam_pipe is not None:
                cov = pose_covariance(
                    axis, end, 0.5 * self.cfg.frames.length_m, frames.T_cam_pipe[:3, :3],
                    np.radians(self.cfg.roll_sigma_deg),
                )  # fmt: skip
        cov_axis = cov_obs = basis = None
        if axis is not None and point is not None:
            d_pub, cov_axis = axis_point_covariance(axis, end, point, self.cfg.frames.length_m)
            basis, cov_obs = observable_covariance(d_pub, cov_axis, end is not None)
        times["end_frames"] = (time.perf_counter() - t2) * 1e3
        track = self._track(axis, end, frame.stamp_ns)
        if self.sequence is not None:
            seen = None if axis is None else (axis.point, axis.direction)
            e = None if end is None else (end.point, end.direction)
            self.sequence.update(frame, s2d, seen, e, mode)
        times["total"] = (time.perf_counter() - t0) * 1e3
        return Detection(
            frame.stamp_ns, frame.seq, s2d, axis, end, frames, point, track, failed, reason, times,
            self.cfg.radius_m, cov, mode, note, "pinhole" if self.ports is None else "flat_port",
            cov_axis, cov_obs, basis,
        )  # fmt: skip

    # -- stages -------------------------------------------------------------------------------

    def _noise_params(self, bias_scale_px: float = 0.0) -> np.ndarray:
        """The settings of each line's own noise (`plane_noise.noise_params`)."""
        cfg = self.cfg
        return noise_params(
            corr_px=cfg.edge_corr_px, floor_px=cfg.line_sigma_floor_px,
            bias_factor=cfg.edge_bias_factor, tilt_bias_factor=cfg.edge_tilt_bias_factor,
            bias_scale_px=bias_scale_px,
        )  # fmt: skip

    def _line_noise(self, ln: Line2D) -> LineNoise:
        """A line's own noise, from its fit (`plane_noise.line_noise`)."""
        return line_noise_of(ln, self._params0)

    def _plane_cov(
        self, ln: Line2D, right: bool, bias_scale_px: float = 0.0
    ) -> tuple[np.ndarray, np.ndarray | None]:
        """A line's (4,) plane in `cam` and its normal's (3, 3) covariance from its own fit.

        bias_scale_px: a measured bias (`plane_noise.line_noise`). The covariance is None
        unless `line_sigma_from_fit` (the fixed `line_sigma_px` serves then).
        """
        params = None
        if self.cfg.line_sigma_from_fit:
            params = self._noise_params(bias_scale_px) if bias_scale_px else self._params0
        return line_plane(ln, self._cams[right], params)

    def _limb_covs(self, s2d: StereoDetection2D, axis: Axis, sigma_r: float) -> np.ndarray:
        """(k, 3, 3) the limbs' normal covariances, in the order of their planes.

        Each line's bias terms are at least the limbs' common bias [px] that a radius error
        sigma_r [m] makes in its camera: a tangent plane turned by b / f about the camera
        moves by b / f times the camera's distance from the axis.
        """
        covs = []
        for right, d in ((False, s2d.left), (True, s2d.right)):
            if not d.found or d.lines is None:
                continue
            w = self._cams[right].centre - axis.point
            dist = float(np.linalg.norm(w - (w @ axis.direction) * axis.direction))
            b_px = (self.rig.right if right else self.rig.left).fx * sigma_r / max(dist, 1e-6)
            covs += [self._plane_cov(ln, right, b_px)[1] for ln in (d.lines.upper, d.lines.lower)]
        return np.array(covs)

    def _axis(
        self, s2d: StereoDetection2D, refit_radius: bool = True
    ) -> tuple[Axis | None, str | None, str | None]:
        planes, centres, cov_list = [], [], []
        for right, d in ((False, s2d.left), (True, s2d.right)):
            if d.found:
                assert d.lines is not None
                for ln in (d.lines.upper, d.lines.lower):
                    plane, cov_n = self._plane_cov(ln, right)
                    planes.append(plane)
                    cov_list.append(cov_n)
                c = self._cams[right].centre
                centres += [c, c]
        if not planes:
            why = f"left: {s2d.left.diagnostics.reason}; right: {s2d.right.diagnostics.reason}"
            return None, "lines", why
        f = self.rig.left.fx
        covs = np.array(cov_list) if self.cfg.line_sigma_from_fit else None
        P, Cs = np.array(planes), np.array(centres)
        r = self.cfg.radius_m if refit_radius else self._radius_pool
        axis = fit_axis(
            P, r, centres=Cs, sigma_rad=self.cfg.line_sigma_px / f, normal_covs=covs,
            refit_radius=refit_radius,
        )  # fmt: skip
        if axis is not None and covs is not None:  # (ports: the ray fit estimates the radius)
            cfg = self.cfg
            sig_r = _sigma_r(axis, cfg.radius_model_sigma_m, cfg.radius_model_floor_m)
            k_b = cfg.edge_bias_radius_factor
            measured = radius_measured(axis, cfg.radius_model_sigma_m)  # (not the default)
            sig_pool = sig_r  # (the limbs' bias terms keep sig_r: a side's share is not pooled)
            if self.ports is None and cfg.pool_radius and refit_radius:
                axis, sig_pool = pooled(axis, sig_r, P, Cs, covs)
            if self.ports is None and k_b > 0 and measured:  # the estimate stays
                axis = covariance_at(axis, P, Cs, self._limb_covs(s2d, axis, k_b * sig_r))
            scale = 1.0  # planes that disagree beyond their noise: chi2 / dof
            if cfg.scale_by_chi2 and axis.dof > 0:
                scale = max(1.0, axis.chi2 / axis.dof)
            if self.ports is None:
                refit = refit_from(axis, P, Cs, covs)  # (the estimate's own weights)
                axis = with_radius_uncertainty(axis, refit, sig_pool, cov_scale=scale)
            elif scale != 1.0:
                axis = replace(axis, cov=axis.cov * scale)
        if axis is None:
            why = "the limb planes do not define an axis (parallel normals, or degenerate)"
            return None, "axis", why
        rms = axis.rms_m
        if len(planes) == 4 and rms > self.cfg.max_axis_rms_m:
            return None, "axis", f"the planes miss the fitted axis by {rms:.3f} m RMS"
        return axis, None, None

    def _axis_or_repair(
        self, frame: StereoFrame, s2d: StereoDetection2D
    ) -> tuple[StereoDetection2D, Axis | None, str | None, str | None]:
        """`_axis`; when it rejects the four limbs (or fits them loosely), the pair repaired."""
        axis, failed, reason = self._axis(s2d)
        cfg = self.cfg
        if not needs_repair(axis, failed, s2d, cfg.limb_repair_band_px, cfg.max_axis_rms_m):
            return s2d, axis, failed, reason
        images, rms = (frame.left, frame.right), cfg.limb_repair_rms_m
        fixed = repair_limbs(self.detector, images, s2d, self._cams, cfg.radius_m, rms,
                             cfg.limb_repair_band_px, self._axis)  # fmt: skip
        return (s2d, axis, failed, reason) if fixed is None else (*fixed, None, None)

    def _axis_rays(
        self, s2d: StereoDetection2D, start: Axis
    ) -> tuple[Axis | None, str | None, str | None]:
        """The axis refitted to the limbs' water rays (flat ports), from the pinhole fit."""
        assert self.ports is not None
        limbs = [
            (ln, right)
            for right, d in ((False, s2d.left), (True, s2d.right))
            if d.found and d.lines is not None
            for ln in (d.lines.upper, d.lines.lower)
        ]
        # the rays keep the fixed sigma: weights from each line's fit made this Huber fit 3x
        # less accurate (tools/bench_consistency.py); its covariance is that of each line's
        # own noise, bias included, moving the line's rays together (counted once)
        sigma = self.cfg.line_sigma_px / self.rig.left.fx
        noises = [self._line_noise(ln) for ln, _ in limbs] if self.cfg.line_sigma_from_fit else None
        axis = axis_from_rays(
            self.ports, limbs, start, sigma, self.cfg.port_radius_sigma_m, line_noises=noises
        )
        if axis is None:
            return None, "axis", "the limb rays do not define an axis"
        return axis, None, None

    def _end(self, axis: Axis, s2d: StereoDetection2D) -> EndPoint | None:
        """The seen terminal: crossings of the axis with every terminal plane, clustered."""
        cands: list[EndPoint] = []
        sigma = self.cfg.frames.end_sigma_rad
        for right, d in ((False, s2d.left), (True, s2d.right)):
            if d.lines is None:
                continue
            centre = self._cams[right].centre
            for ln in d.lines.terminals:
                plane, cov_n = self._plane_cov(ln, right)  # (None: end_sigma_rad serves)
                if self.ports is not None:
                    plane, centre = terminal_plane_from_rays(self.ports, ln, right, plane)
                e = end_point(
                    axis, plane, centre=centre, sigma_rad=sigma, normal_cov=cov_n,
                    max_incidence_rad=self.cfg.frames.max_end_incidence_rad,
                )  # fmt: skip
                if e is not None:
                    cands.append(e)
        if not cands:
            return None
        s = np.array([(e.point - axis.point) @ axis.direction for e in cands])
        groups = [np.flatnonzero(np.abs(s - si) < self.cfg.end_cluster_m) for si in s]
        # The end seen in most planes; on a tie, the one nearer the camera.
        rank = [(len(groups[i]), -float(np.linalg.norm(e.point))) for i, e in enumerate(cands)]
        group = [cands[j] for j in groups[rank.index(max(rank))]]
        return fuse_crossings(axis, group, self.cfg.end_consistency_sigma)

    def _axis_point(self, axis: Axis, end: EndPoint | None, s2d: StereoDetection2D) -> np.ndarray:
        """Mid-pipe when an end is seen; else the axis point under the seen limbs' middle."""
        if end is not None:
            return end.point + 0.5 * self.cfg.frames.length_m * end.direction
        d = s2d.left if s2d.left.found else s2d.right
        right = d is s2d.right
        assert d.lines is not None
        cam = self.rig.right if right else self.rig.left
        mid_px = np.vstack([d.lines.upper.endpoints, d.lines.lower.endpoints]).mean(axis=0)
        ray = np.linalg.solve(cam.K, np.append(mid_px, 1.0))
        if right:
            ray = self.T_cam_right[:3, :3] @ ray
        c = self.T_cam_right[:3, 3] if right else np.zeros(3)
        # The axis point closest to the ray c + t ray.
        u, w0 = axis.direction, axis.point - c
        a, b, e = u @ u, u @ ray, ray @ ray
        den = a * e - b * b
        s = (b * (ray @ w0) - e * (u @ w0)) / den if abs(den) > 1e-12 else 0.0
        return axis.point + s * u

    def _track(self, axis: Axis | None, end: EndPoint | None, stamp_ns: int) -> TrackState | None:
        """One tracker step, its time step from the stamps (no odometry: a static camera)."""
        if self.pose_tracker is None:
            return None
        dt_s = None
        if self._last_stamp_ns is not None and stamp_ns > self._last_stamp_ns:
            dt_s = (stamp_ns - self._last_stamp_ns) * 1e-9
        self._last_stamp_ns = stamp_ns
        if axis is not None and end is not None:
            return self.pose_tracker.step(end=along_axis(axis, end, 0.0), dt_s=dt_s)
        return self.pose_tracker.step(axis=axis, dt_s=dt_s)
