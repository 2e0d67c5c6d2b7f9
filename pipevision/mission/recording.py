"""A rerun recording of one trial (rerun-sdk 0.41), written to an .rrd file.

Logged on the `sim_time` timeline: both camera images with the measured pipe (axis and end
projected as 2D lines and points), the 3D scene (floor outline, the true pipe, the tracked
pipe, the vehicle and end-effector poses and paths), tracked versus true pipe position, the
action activations a_p of every task, the vehicle reference / true / feedback velocities, the
arm joint references, the gripper current and the phase.

Note: `pipevision.io.rerun_log` (the project's rerun logging, another issue) did not exist when
this was written; when it lands this module should log through it.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import rerun as rr

from pipevision.mission.perception import PipeMeasurement
from pipevision.sim.render import RenderedPair


def _project(cam: Any, P_cam: np.ndarray) -> np.ndarray:
    """(N, 2) pixels of (N, 3) camera points, rows with z <= 0 dropped."""
    P = P_cam[P_cam[:, 2] > 0.05]
    return np.asarray(cam.project(P)) if len(P) else np.zeros((0, 2))


class TrialRecorder:
    """Logs a trial to `path` (.rrd) with its own recording stream."""

    def __init__(self, path: str | Path, application_id: str = "pipevision_mission") -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.rec = rr.RecordingStream(application_id)
        self.rec.save(str(self.path))
        self.rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_DOWN, static=True)
        self._path_vehicle: list[np.ndarray] = []
        self._path_ee: list[np.ndarray] = []
        self._phase = ""

    def _time(self, t: float) -> None:
        self.rec.set_time("sim_time", duration=float(t))

    def pair(
        self,
        t: float,
        pair: RenderedPair,
        m: PipeMeasurement,
        track: Any,
        T_world_vehicle_est: np.ndarray,
        T_vehicle_cam: np.ndarray,
    ) -> None:
        """Log one processed stereo pair and its measurement."""
        self._time(t)
        rec = self.rec
        T_right_cam = np.linalg.inv(pair.truth.T_cam_right)
        for side, img, cam, T in (
            ("left", pair.left, pair.rig.left, np.eye(4)),
            ("right", pair.right, pair.rig.right, T_right_cam),
        ):
            rec.log(
                f"camera/{side}/image", rr.Image(img, color_model="BGR").compress(jpeg_quality=85)
            )
            if not m.valid or m.axis_point is None or m.axis_dir is None:
                rec.log(f"camera/{side}/pipe", rr.Clear(recursive=True))
                continue
            s = np.linspace(-0.6, 0.6, 25)[:, None]
            P = m.axis_point + s * m.axis_dir
            P = P @ T[:3, :3].T + T[:3, 3]
            rec.log(
                f"camera/{side}/pipe/axis",
                rr.LineStrips2D([_project(cam, P)], colors=[255, 0, 255]),
            )
            if m.end_point is not None:
                e = (T[:3, :3] @ m.end_point + T[:3, 3]).reshape(1, 3)
                rec.log(
                    f"camera/{side}/pipe/end",
                    rr.Points2D(_project(cam, e), radii=3, colors=[0, 255, 0]),
                )
        rec.log("status/detected", rr.Scalars(float(m.valid)))
        if track is not None and track.position is not None:
            R, o = T_world_vehicle_est[:3, :3], T_world_vehicle_est[:3, 3]
            p = R @ track.position + o
            d = R @ track.direction
            rec.log(
                "world/pipe_tracked",
                rr.LineStrips3D([[p - 0.5 * d, p + 0.5 * d]], colors=[255, 0, 255], radii=0.01),
            )
            true_p = (pair.truth.T_world_cam @ np.append(pair.truth.pipes[0].axis_point, 1.0))[:3]
            err = p - true_p
            across = err - (err @ d) * d
            rec.log(
                "pose_error/tracked_vs_true_across_axis_m",
                rr.Scalars(float(np.linalg.norm(across))),
            )
            rec.log("pose_error/tracked_vs_true_along_axis_m", rr.Scalars(float(abs(err @ d))))

    def state(
        self,
        t: float,
        trial: Any,
        T_wv_est: np.ndarray,
        T_world_ee: np.ndarray,
        out: Any,
        meas: Any,
    ) -> None:
        """Log the 3D scene, activations, velocities and the phase at one control step."""
        self._time(t)
        rec, plant = self.rec, trial.plant
        from pipevision.mission.loop import true_pose

        T_wv = true_pose(plant)
        for name, T in (("vehicle", T_wv), ("vehicle_nav", T_wv_est), ("ee", T_world_ee)):
            rec.log(f"world/{name}", rr.Transform3D(translation=T[:3, 3], mat3x3=T[:3, :3]))
        self._path_vehicle.append(T_wv[:3, 3].copy())
        self._path_ee.append(T_world_ee[:3, 3].copy())
        rec.log("world/paths/vehicle", rr.LineStrips3D([np.array(self._path_vehicle)]))
        rec.log("world/paths/ee", rr.LineStrips3D([np.array(self._path_ee)], colors=[255, 160, 0]))
        Tp = trial._T_world_pipe
        h = 0.5 * trial.world.pipe.length_m * Tp[:3, 0]
        rec.log(
            "world/pipe_true",
            rr.LineStrips3D([[Tp[:3, 3] - h, Tp[:3, 3] + h]], colors=[230, 200, 0], radii=0.05),
        )
        for k, a in trial.actions.task_activations(t).items():
            rec.log(f"activation/{k}", rr.Scalars(a))
        nu = plant.vehicle.nu
        for i, n in enumerate(("u", "v", "w", "p", "q", "r")):
            rec.log(f"vehicle/{n}/reference", rr.Scalars(float(out.v_ref[i])))
            rec.log(f"vehicle/{n}/true", rr.Scalars(float(nu[i])))
            rec.log(f"vehicle/{n}/feedback", rr.Scalars(float(meas.nu_feedback[i])))
        for i, qd in enumerate(out.qdot_ref):
            rec.log(f"arm/qdot_ref/joint_{i + 1}", rr.Scalars(float(qd)))
        rec.log("gripper/current_A", rr.Scalars(float(meas.gripper_current_A)))
        if trial.sup.phase != self._phase:
            self._phase = trial.sup.phase
            rec.log("status/phase", rr.TextLog(self._phase))

    def close(self) -> Path:
        """Flush the recording; returns its path."""
        self.rec.flush()
        self.rec.disconnect()
        return self.path
