"""A rerun recording of one trial, written to an .rrd file through `pipevision.io.rerun.log`.

`RerunLogger` draws what every detection recording has, with the camera subtree rooted at
`world/vehicle/cam` (the TRUE vehicle pose, so the frusta, images and arm move with the
vehicle in the NED world): both images with the measured axis (orange) and, with the vision
pipeline, its ROI mask and fitted lines (green); the measured pipe (cylinder, or its axis), the
true pipe and the arm in `cam`; the `pose/*` series of measured versus true pipe in `cam`.

What only the mission has is logged here, on the same `stamp` timeline (simulated time):
the NED scene (`world/vehicle` true pose, `world/vehicle_nav` navigation pose, `world/ee`,
their paths, the tracked pipe in world through the navigation pose, and the true pipe in world
once the cameras stop: lift, transport, abort), the tracked-versus-true pipe error, the true
ee-to-axis error, every task's activation a_p, the vehicle reference / true / feedback
velocities, the arm joint references, the gripper current and the supervisor's phase.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from pipevision.io.rerun.blueprint import Eye, eye_looking_at
from pipevision.io.rerun.draw import axis_lines
from pipevision.io.rerun.log import RerunLogger, detection_overlays
from pipevision.mission.metrics import ee_axis_error
from pipevision.mission.perception import PipeMeasurement
from pipevision.sim.render.renderer import RenderedPair
from pipevision.vision.detection import Detection
from pipevision.vision.frame import StereoFrame
from pipevision.vision.pose.pose_tracking import TrackState

if TYPE_CHECKING:
    from pipevision.control.kcl import KclOutput
    from pipevision.mission.loop import Trial
    from pipevision.sim.plant.plant import PlantMeasurements

#: Entity path of the LEFT camera frame: the cameras ride on the true vehicle pose.
CAM_ROOT = "world/vehicle/cam"
#: Extra time-series views of the blueprint: (name, origin).
SERIES = (
    ("task activations a_p", "/activation"),
    ("arm qdot_ref [rad/s]", "/arm"),
    ("ee error (true) [m, rad]", "/ee_error"),
    ("vehicle velocity: reference, true, feedback", "/vehicle"),
    ("tracked vs true pipe [m]", "/pose_error"),
    ("gripper current [A]", "/gripper"),
)
_VISION_PHASES = ("survey", "approach", "closing")
_NO_LINE = np.zeros((0, 3))


def _ns(t: float) -> int:
    return int(round(t * 1e9))


def measurement_json(m: PipeMeasurement, radius_m: float) -> dict[str, Any]:
    """The `detect --json`-like object of a measurement, for `RerunLogger.log_frame`."""

    def arr(x: np.ndarray | None) -> list[Any] | None:
        return None if x is None else np.asarray(x, float).tolist()

    return {
        "detected": bool(m.valid),
        "axis_point": arr(m.axis_point),
        "axis_dir": arr(m.axis_dir),
        "end_point": arr(m.end_point),
        "T_cam_pipe": arr(m.T_cam_pipe),
        "radius": radius_m,
        "diagnostics": {"reason": m.reason} if m.reason else None,
    }


class TrialRecorder:
    """Logs a trial to rerun; the `RerunLogger` opens at the trial's first call.

    `path`: a .rrd file, "web" (a viewer served here) or a rerun+http:// viewer's URL.
    """

    def __init__(
        self, path: str | Path, application_id: str = "pipevision_mission", jpeg_quality: int = 75
    ) -> None:
        text = str(path)
        self.path: str | Path = Path(path) if text.endswith(".rrd") else text
        self.application_id, self.jpeg_quality = application_id, jpeg_quality
        self.log: RerunLogger | None = None
        self._path_vehicle: list[np.ndarray] = []
        self._path_ee: list[np.ndarray] = []
        self._phase = ""
        self._seq = 0

    def _open(self, trial: Trial) -> RerunLogger:
        """The logger, created with the trial's rig, robot and pipe (static entities)."""
        if self.log is None:
            from pipevision.mission.loop import true_pose

            self.log = log = RerunLogger(
                self.path,
                rig=trial.renderer.out_rig,
                robot=trial.robot,
                pipe_length_m=trial.world.pipe.length_m,
                jpeg_quality=self.jpeg_quality,
                app_id=self.application_id,
                root=CAM_ROOT,
                scene_origin="/world",
                series=SERIES,
                stamps="duration",
                flush_tick_s=2.0,  # ~45 series at 10 Hz: fewer, larger chunks
                eye=scene_eye(
                    true_pose(trial.plant), trial.T_world_pipe, trial.world.pipe.length_m
                ),
            )
            log.log_pose("world", np.eye(4), static=True, xyz="FRD")  # NED: x N, y E, z down
            log.log_pose(CAM_ROOT, trial.robot.T_vehicle_cam, static=True)
        return self.log

    def pair(
        self,
        t: float,
        trial: Trial,
        pair: RenderedPair,
        m: PipeMeasurement,
        track: TrackState | None,
        T_world_vehicle_est: np.ndarray,
        detection: Detection | None = None,
    ) -> None:
        """Log one processed stereo pair, its measurement and the tracked pipe.

        Args:
            t: time of the pair [s].
            trial: the running `Trial`.
            pair: the rendered pair (images, truth).
            m: its measurement in `cam`.
            track: the grasp tracker's state after the update (or None).
            T_world_vehicle_est: (4, 4) navigation pose of the vehicle.
            detection: the vision pipeline's raw `Detection` (ROI masks, fitted lines), if any.
        """
        log, stamp = self._open(trial), _ns(t)
        frame = StereoFrame(pair.left, pair.right, stamp, seq=self._seq, source="render")
        self._seq += 1
        kinds = ("left/fitted", "right/fitted", "left/axis", "right/axis")
        lines: dict[str, Any] = dict.fromkeys(kinds, _NO_LINE)  # cleared unless found
        masks: dict[str, Any] = {}
        if detection is not None:
            masks, fitted = detection_overlays(detection, pair.left.shape[:2])
            lines.update(fitted)
        if m.valid and m.axis_point is not None and m.axis_dir is not None:
            lines.update(axis_lines(m.axis_point, m.axis_dir, pair.rig))
        radius = trial.world.pipe.radius_m
        log.log_frame(
            frame, measurement_json(m, radius), truth=pair.truth, masks=masks or None, lines=lines
        )
        if track is None or track.position is None:
            return
        R, o = T_world_vehicle_est[:3, :3], T_world_vehicle_est[:3, 3]
        p, d = R @ track.position + o, R @ track.direction
        strip = [[p - 0.5 * d, p + 0.5 * d]]
        log.log_strips3d("world/pipe_tracked", strip, stamp, color=(255, 0, 255), radius=0.01)
        if pair.truth.pipes:
            true_p = (pair.truth.T_world_cam @ np.append(pair.truth.pipes[0].axis_point, 1.0))[:3]
            err = p - true_p
            across = err - (err @ d) * d
            log.log_scalars(
                "pose_error",
                {"across_axis_m": float(np.linalg.norm(across)), "along_axis_m": abs(err @ d)},
            )

    def state(
        self,
        t: float,
        trial: Trial,
        T_wv_est: np.ndarray,
        T_world_ee: np.ndarray,
        out: KclOutput,
        meas: PlantMeasurements,
    ) -> None:
        """Log the NED scene, activations, velocities, errors and the phase at a control step."""
        from pipevision.mission.loop import true_pose

        log, s, plant = self._open(trial), _ns(t), trial.plant
        T_wv = true_pose(plant)
        log.log_pose("world/vehicle", T_wv, s)
        log.log_pose("world/vehicle_nav", T_wv_est)
        log.log_pose("world/ee", T_world_ee)
        log.log_arm(plant.arm.q)
        self._path_vehicle.append(T_wv[:3, 3].copy())
        self._path_ee.append(T_world_ee[:3, 3].copy())
        log.log_strips3d("world/paths/vehicle", np.array(self._path_vehicle))
        log.log_strips3d("world/paths/ee", np.array(self._path_ee), color=(255, 160, 0))
        phase = trial.sup.phase
        if phase not in _VISION_PHASES:  # no more pairs: the true pipe (held or not) in world
            if self._phase in _VISION_PHASES:
                log.clear(f"{CAM_ROOT}/pipe")
            Tp, pipe = trial.T_world_pipe, trial.world.pipe
            h = 0.5 * pipe.length_m * Tp[:3, 0]
            strip = [[Tp[:3, 3] - h, Tp[:3, 3] + h]]
            log.log_strips3d("world/pipe_true", strip, color=(0, 220, 120), radius=pipe.radius_m)
        e, a = ee_axis_error(T_world_ee, trial.T_world_pipe, trial.world.pipe.length_m)
        log.log_scalars("ee_error", {"to_axis_m": e, "angle_rad": a})
        log.log_scalars("activation", trial.actions.task_activations(t))
        nu = plant.vehicle.nu
        for i, n in enumerate(("u", "v", "w", "p", "q", "r")):
            v = {"reference": out.v_ref[i], "true": nu[i], "feedback": meas.nu_feedback[i]}
            log.log_scalars(f"vehicle/{n}", v)
        log.log_scalars("arm/qdot_ref", {f"joint_{i + 1}": qd for i, qd in enumerate(out.qdot_ref)})
        log.log_scalars("gripper/current_A", float(meas.gripper_current_A))
        if phase != self._phase:
            self._phase = phase
            log.log_text("status/phase", phase)

    def close(self) -> str | Path:
        """Flush and compact the recording (an empty one if the trial never logged).

        Returns:
            Its path, or the viewer's target.
        """
        if self.log is None:
            self.log = RerunLogger(self.path, app_id=self.application_id, root=CAM_ROOT)
        self.log.close()
        return self.path

    def size_summary(self) -> str:
        """The closed recording's size, e.g. "14.2 MB, 257 stereo pairs, 55 kB per pair"."""
        if not isinstance(self.path, Path):
            return f"{self._seq} stereo pairs, streamed to {self.path}"
        size_B = self.path.stat().st_size
        per_pair = f", {size_B / 1e3 / self._seq:.0f} kB per pair" if self._seq else ""
        return f"{size_B / 1e6:.1f} MB, {self._seq} stereo pairs{per_pair}"


def scene_eye(T_world_vehicle: np.ndarray, T_world_pipe: np.ndarray, pipe_length_m: float) -> Eye:
    """The 3D view's eye in NED: the vehicle and the pipe side by side, seen from above."""
    p, d = T_world_pipe[:3, 3], T_world_pipe[:3, 0]
    ends = [p - 0.5 * pipe_length_m * d, p + 0.5 * pipe_length_m * d]
    return eye_looking_at([T_world_vehicle[:3, 3], *ends, p], up=(0.0, 0.0, -1.0))
