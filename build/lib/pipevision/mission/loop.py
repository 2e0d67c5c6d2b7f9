"""The closed loop of one trial: renderer -> perception -> tracker -> TPIK 1, TPIK 2 -> plant.

Every `arm_period_s` (0.02 s) the loop reads the plant's measurements (navigation pose, joint
encoders, velocity feedback, gripper current), runs the supervisor and the kinematic control
layer (TPIK 2 every step, TPIK 1 every `vehicle_period_s`) and advances the plant, whose own
loops run inside it (vehicle DCL 50 Hz, arm loops 100 Hz, physics 100 Hz). Every
`1 / vision_rate_hz` (0.1 s), while the phase needs vision, it renders the stereo pair at the
TRUE state and feeds the measurement to the tracker with the navigation's odometry.

Compensation (III-B9) on: TPIK 2 imposes the plant's velocity feedback `nu_feedback`. Off: it
imposes the vehicle reference just sent (the vehicle is assumed to track it), with roll and
pitch from the feedback (they are passive). With the vehicle not controlled (a pilot holds it)
the vehicle reference is zero and so is the imposed velocity.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from functools import lru_cache
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pinocchio as pin

from pipevision.calib_files import load_stereo
from pipevision.control import KclConfig, KinematicControl, TaskContext, UvmsModel
from pipevision.control.maris import Q_ARM_STOW
from pipevision.control.tasks_vehicle import wrap_angle
from pipevision.mission.capture import GripperGeometry
from pipevision.mission.conditions import MissionCondition, get_condition
from pipevision.mission.metrics import TrialMetrics, ee_axis_error
from pipevision.mission.perception import Perception, PipelinePerception, TruthPerception
from pipevision.mission.schemes import scheme_actions, station_goal
from pipevision.mission.supervisor import MissionSupervisor, Observation, mission_actions
from pipevision.mission.target import GraspGoal, GraspTarget
from pipevision.mission.trial import TrialConfig, TrialResult
from pipevision.mission.world import draw_world
from pipevision.robot import Q_ARM_GRASP, RobotModel
from pipevision.sim.plant.plant import Plant, PlantConfig
from pipevision.sim.plant.sensors import DvlConfig, GyroConfig, SensorSuiteConfig
from pipevision.sim.render.files import DEFAULT_CALIB
from pipevision.sim.render.renderer import Renderer
from pipevision.sim.render.scene import Pipe, Scene
from pipevision.transforms import invert_T, make_T
from pipevision.vehicle_params import VehicleParams

if TYPE_CHECKING:
    from pipevision.mission.recording import TrialRecorder

Progress = Callable[[float, str, str], None]  # (t [s], phase, text)


@lru_cache(maxsize=4)
def _models(urdf: str | None = None) -> tuple[RobotModel, UvmsModel, GripperGeometry]:
    """Robot model, free-floating control model and finger geometry (cached per process)."""
    robot = RobotModel.load(urdf)
    return robot, UvmsModel(robot), GripperGeometry(robot)


@lru_cache(maxsize=4)
def _renderer(calib: str, scale: float, water: str, segments: int, ss: bool) -> Renderer:
    rig = load_stereo(calib)
    if scale < 1.0:
        rig = rig.scaled(2.0 * scale)
    return Renderer(
        rig,
        water,
        robot=_models()[0],
        binning=1 if scale == 1.0 else 2,
        pipe_segments=segments,
        supersample=ss,
    )


def nav_pose(plant: Plant) -> np.ndarray:
    """(4, 4) T_world_vehicle from the navigation filters (ZYX roll, pitch, yaw)."""
    est = plant.navigation.estimate()
    r, p, y = est.rpy
    return make_T(pin.rpy.rpyToMatrix(r, p, y), est.p_ned)


def true_pose(plant: Plant) -> np.ndarray:
    """(4, 4) true T_world_vehicle."""
    return make_T(plant.vehicle.R_ned_body, plant.vehicle.p_ned)


def pipe_at(T_world_pipe: np.ndarray, like: Pipe) -> Pipe:
    """The pipe `like` (its length, radius, colour) with its frame at `T_world_pipe` (x: axis)."""
    h = 0.5 * like.length_m * T_world_pipe[:3, 0]
    e0, e1 = T_world_pipe[:3, 3] - h, T_world_pipe[:3, 3] + h
    return Pipe(tuple(e0), tuple(e1), radius_m=like.radius_m, rgb=like.rgb)


class Trial:
    """One closed-loop grasp trial; `run()` returns its `TrialResult`."""

    def __init__(
        self,
        condition: str | MissionCondition,
        config: TrialConfig | None = None,
        *,
        calib: str | Path | None = None,
        recorder: TrialRecorder | None = None,
        progress: Progress | None = None,
    ) -> None:
        self.cond = cond = get_condition(condition)
        self.config = c = config if config is not None else TrialConfig()
        self.robot, self.model, self.fingers = _models()
        self.world = w = draw_world(
            np.random.default_rng(np.random.SeedSequence([c.seed, 1])),
            cond,
            c.scenario,
            self.robot,
        )
        sensors = SensorSuiteConfig(
            dvl=DvlConfig(enabled=cond.dvl, floor_depth_m=w.floor.depth_m),
            gyro=GyroConfig(noise_std_rad_s=c.gyro_noise_std_rad_s),
            seed=c.seed,
        )
        pc = PlantConfig(
            vehicle=VehicleParams(current_ned_m_s=tuple(w.current_ned_m_s)),
            sensors=sensors,
            feedback_filter=cond.feedback_filter,
        )
        self.plant = Plant(pc, q0=Q_ARM_STOW)
        self.plant.reset(w.p0_ned, (0.0, 0.0, w.yaw0_rad), Q_ARM_STOW)
        self.renderer = _renderer(
            str(calib or DEFAULT_CALIB), c.image_scale, cond.water, c.pipe_segments, c.supersample
        )
        self.perception: Perception = (
            TruthPerception(c.seed)
            if c.perception == "truth"
            else PipelinePerception(self.renderer.out_rig)
        )
        self.actions = scheme_actions(mission_actions(self.model), c.scheme)
        kc = KclConfig(
            v_max=c.vehicle_v_max,
            vehicle_period=c.vehicle_period_s,
            arm_period=c.arm_period_s,
            single_tpik=c.scheme == "single_tpik",
        )
        self.kcl = KinematicControl(self.model, self.actions, kc)
        self.target = GraspTarget(self.robot.T_vehicle_cam)
        self.sup = MissionSupervisor(c)
        self.metrics = TrialMetrics()
        self.recorder, self.progress = recorder, progress
        names = list(self.model.model.names)
        self._iv_arm = [
            self.model.model.joints[names.index(j)].idx_v for j in self.robot.arm_joint_names
        ]
        self._pin_data = self.model.model.createData()
        self.T_world_pipe = make_T(
            np.column_stack(_pipe_axes(w.pipe)), w.pipe.center_world
        )  # the true pipe (moves with the ee once held)
        self._T_ee_pipe_held: np.ndarray | None = None
        self._goal: GraspGoal | None = None
        self._hold = (w.p0_ned.copy(), w.yaw0_rad)
        self._z_lift = np.nan  # navigation depth when the lift began
        self._T_lift_ee: np.ndarray | None = None  # estimated ee pose when it began
        self._action = ""
        self._v_sent = np.zeros(6)
        self._T_vehicle_ee_grasp = self.model.kinematics(
            self.model.configuration(Q_ARM_GRASP, np.eye(4))
        ).T("ee")  # sequential: the station puts the ee on the goal with the arm in this shape
        self.k = 0

    # ------------------------------------------------------------------ one step
    def _vision(self, t: float, T_wv_est: np.ndarray, q: np.ndarray) -> None:
        c, plant = self.config, self.plant
        T_wv = true_pose(plant)
        pipe = pipe_at(self.T_world_pipe, self.world.pipe)
        scene = Scene(
            self.world.floor,
            (pipe,),
            T_world_vehicle=T_wv,
            q_arm=plant.arm.q.copy(),
            q_fingers=plant.gripper.angle_rad,
        )
        pair = self.renderer.render(scene, seed=c.seed * 1_000_003 + self.k)
        R_world_cam = T_wv_est[:3, :3] @ self.robot.T_vehicle_cam[:3, :3]
        m = self.perception.measure(
            pair, t, q, R_world_cam.T @ np.array([0.0, 0.0, 1.0]),
            T_world_cam=T_wv_est @ self.robot.T_vehicle_cam,
        )  # fmt: skip
        st = self.target.update(m, T_wv_est)
        self.metrics.pair(m.valid)
        if self.recorder is not None:
            detection = self.perception.last_detection
            self.recorder.pair(t, self, pair, m, st, T_wv_est, detection=detection)

    def _context(self, T_wv_est: np.ndarray, fb: np.ndarray, t: float) -> TaskContext:
        cond, w = self.cond, self.world
        if not cond.vehicle_controlled:
            v_imposed = fb.copy() if cond.compensation else np.zeros(6)
        elif cond.compensation:
            v_imposed = fb.copy()
        else:
            v_imposed = self._v_sent.copy()
            v_imposed[3:5] = fb[3:5]
        p_goal, heading = self._hold
        if self.sup.phase == "survey" and cond.start == "survey":
            p = T_wv_est[:3, 3]
            d = w.survey_goal_ned - p
            dist = float(np.linalg.norm(d))
            step = min(dist, self.config.survey_speed_m_s / 0.3)  # carrot: gain 0.3 /s
            p_goal = p + (d / dist * step if dist > 1e-6 else 0.0)
            p_goal[2] = w.survey_goal_ned[2]
        grasp = self._goal if self.sup.phase in ("approach", "closing") else None
        T_ee_goal = None if grasp is None else grasp.T_world_grasp
        if self.sup.phase in ("lift", "abort", "done") and self._T_lift_ee is not None:
            T_ee_goal = self._T_lift_ee.copy()  # rise with the vehicle at 0.1 m/s
            T_ee_goal[2, 3] -= min(self.config.lift_m, 0.1 * (t - self.sup.t_phase))
        return TaskContext(
            v_measured=v_imposed,
            T_world_grasp=T_ee_goal,
            p_world_target=None if grasp is None else grasp.p_world_target,
            p_world_vehicle_goal=p_goal,
            heading_goal=heading,
            floor_z=w.floor.depth_m,
        )

    def _gripper(self, T_world_ee: np.ndarray) -> bool:
        """Contact geometry while closing, the pipe attached once held; True: finger in floor."""
        g, pipe = self.plant.gripper, self.world.pipe
        if self._T_ee_pipe_held is not None:
            self.T_world_pipe = T_world_ee @ self._T_ee_pipe_held
        elif self.sup.phase == "closing":
            T_ee_pipe = invert_T(T_world_ee) @ self.T_world_pipe
            cap = self.fingers.capture(T_ee_pipe, pipe.radius_m, pipe.length_m)
            ca = cap.contact_angle_rad
            g.contact_angle_rad = ca if ca is not None and ca >= g.motor_angle_rad - 0.02 else None
            if g.in_contact:
                self._T_ee_pipe_held = T_ee_pipe
        P = self.fingers.finger_points(g.angle_rad) @ T_world_ee[:3, :3].T + T_world_ee[:3, 3]
        return bool(P[:, 2].max() > self.world.floor.depth_m + 0.01)

    def step(self) -> None:
        """Advance the whole system by one arm period."""
        c, plant, sup = self.config, self.plant, self.sup
        t = self.k * c.arm_period_s
        meas = plant.measurements()
        T_wv_est = nav_pose(plant)
        q = meas.q
        c_est = self.model.configuration(q, T_wv_est)
        every = round(c.vision_period_s / c.arm_period_s)
        if self.k % every == 0 and sup.phase in ("survey", "station", "approach", "closing"):
            self._vision(t, T_wv_est, q)
        T_world_ee_est = self.model.kinematics(c_est).T("ee")
        goal = self.target.goal(T_wv_est, T_world_ee_est[:3, :3], t)
        if goal is not None:
            self._goal = goal  # else the last goal is held in world (dead reckoning)
        err, ang = (
            (np.inf, np.inf)
            if self._goal is None
            else grasp_error(T_world_ee_est, self._goal.T_world_grasp)
        )
        c_true = self.model.configuration(plant.arm.q, true_pose(plant))
        T_world_ee = self.model.kinematics(c_true).T("ee")
        floor = self._gripper(T_world_ee)
        phase_before = sup.phase
        st_err, st_yaw = np.inf, np.inf
        if sup.phase == "station" and self._goal is not None:
            p_st, yaw_st = station_goal(self._goal.T_world_grasp, self._T_vehicle_ee_grasp)
            self._hold = (p_st, yaw_st)  # held in the approach that follows
            st_err = float(np.linalg.norm(T_wv_est[:3, 3] - p_st))
            yaw = float(np.arctan2(T_wv_est[1, 0], T_wv_est[0, 0]))
            st_yaw = abs(float(wrap_angle(yaw - yaw_st)))
        risen = float(self._z_lift - T_wv_est[2, 3]) if np.isfinite(self._z_lift) else 0.0
        sup.step(
            Observation(
                t,
                self.target.valid,
                err,
                ang,
                meas.gripper_current_A,
                plant.gripper.motor_angle_rad,
                q,
                risen,
                floor,
                st_err,
                st_yaw,
            )
        )
        if sup.phase != phase_before:
            self._phase_changed(phase_before, T_wv_est, T_world_ee)
            if sup.phase in ("lift", "abort"):
                self._T_lift_ee = T_world_ee_est
        if sup.action != self._action:
            self.actions.set_action(sup.action, t)
            self.metrics.action_changed(t)
            self._action = sup.action
        hold = c.scheme == "sequential" and sup.phase in ("approach", "closing")
        out = self.kcl.step(c_est, self._context(T_wv_est, meas.nu_feedback, t), t, hold)
        v_cmd = out.v_ref if self.cond.vehicle_controlled else np.zeros(6)
        self._v_sent = v_cmd
        if c.arm_coupling and self.k % 5 == 0:
            plant.set_arm_coupling(self._coupling(c_true))
        plant.gripper.set_command(sup.gripper_command)
        self.metrics.control(sup.phase, out.qdot_ref, meas.nu_feedback, plant.vehicle.nu, v_cmd)
        self.metrics.arm(t, out.qdot_ref, plant.arm.q, (self.model.q_min, self.model.q_max))
        if self.recorder is not None and self.k % every == 0:
            self.recorder.state(t, self, T_wv_est, T_world_ee, out, meas)
        if self.progress is not None and self.k % round(1.0 / c.arm_period_s) == 0:
            grasping = sup.phase in ("approach", "closing") and np.isfinite(err)
            text = f"ee error {err * 100:5.1f} cm" if grasping else f"{sup.phase}"
            self.progress(t, sup.phase, f"{text}, pairs {self.metrics.n_pairs}")
        plant.step(v_cmd, out.qdot_ref, c.arm_period_s)
        self.k += 1

    def _coupling(self, c_true: np.ndarray) -> np.ndarray:
        """(6, 7) M_vq for the plant, made consistent with the arm's share of the inertia.

        The plant's vehicle has the hull's inertia and added mass M_p only; the floating-base
        dynamics have M_vv = M_p + M_arm in  M_vv v' + M_vq q'' = tau. Passing
        M_p M_vv^-1 M_vq gives the plant's v' = M_p^-1 (tau - ...) the true response to q''.
        """
        M = pin.crba(self.model.model, self._pin_data, c_true)
        M = np.triu(M) + np.triu(M, 1).T
        vp = self.plant.config.vehicle
        M_p = np.diag(vp.mass_diag)
        M_hull = np.diag([vp.mass_kg] * 3 + list(vp.inertia_kg_m2))
        M_vv = M_p + M[:6, :6] - M_hull
        return M_p @ np.linalg.solve(M_vv, M[:6, self._iv_arm])

    def _phase_changed(self, before: str, T_wv_est: np.ndarray, T_world_ee: np.ndarray) -> None:
        pipe = self.world.pipe
        if before == "approach" or (self.sup.phase == "abort" and before != "closing"):
            e, a = ee_axis_error(T_world_ee, self.T_world_pipe, pipe.length_m)
            self.metrics.at_closure(e, a)
        if self.sup.phase in ("lift", "abort"):
            yaw = float(np.arctan2(T_wv_est[1, 0], T_wv_est[0, 0]))
            self._z_lift = float(T_wv_est[2, 3])
            up = np.array([0.0, 0.0, self.config.lift_m])
            self._hold = (T_wv_est[:3, 3] - up, yaw)

    def run(self) -> TrialResult:
        """Step until the supervisor is done; the result."""
        wall0 = time.perf_counter()
        c = self.config
        t_max = c.survey_timeout_s + c.grasp_timeout_s + c.transport_timeout_s + 2 * c.abort_s
        while not self.sup.done and self.k * c.arm_period_s < t_max:
            self.step()
        if not self.sup.done:
            self.sup.abort("grasp_timeout", self.k * c.arm_period_s)
            self.sup.t_end = self.k * c.arm_period_s
        c_true = self.model.configuration(self.plant.arm.q, true_pose(self.plant))
        T_world_ee = self.model.kinematics(c_true).T("ee")
        final = ee_axis_error(T_world_ee, self.T_world_pipe, self.world.pipe.length_m)[0]
        rec = "" if self.recorder is None else str(self.recorder.close())
        return self.metrics.result(
            self.cond.name, c.seed, self.sup, final, time.perf_counter() - wall0, rec, c.scheme
        )


def grasp_error(T_world_ee: np.ndarray, T_world_grasp: np.ndarray) -> tuple[float, float]:
    """The grasp error that matters for the fingers.

    Returns:
        (distance [m] of the ee origin from the goal's y line (the pipe axis), largest angle
        [rad] between the ee's y and z axes and the goal's, y sign-free).
    """
    d = T_world_ee[:3, 3] - T_world_grasp[:3, 3]
    y = T_world_grasp[:3, 1]
    err = float(np.linalg.norm(d - (d @ y) * y))
    ay = float(np.arccos(min(1.0, abs(float(T_world_ee[:3, 1] @ y)))))
    az = float(np.arccos(np.clip(T_world_ee[:3, 2] @ T_world_grasp[:3, 2], -1.0, 1.0)))
    return err, max(ay, az)


def _pipe_axes(pipe: Pipe) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Columns of the `pipe` frame in world: x along the axis, z gravity made orthogonal."""
    from pipevision.transforms import frame_from_axis_and_gravity

    R = frame_from_axis_and_gravity(pipe.direction_world, np.array([0.0, 0.0, 1.0]))
    return R[:, 0], R[:, 1], R[:, 2]


def closed_loop(
    condition: str | MissionCondition,
    config: TrialConfig | None = None,
    **kwargs: Any,
) -> TrialResult:
    """Run one trial (keyword arguments: those of `Trial`)."""
    return Trial(condition, config, **kwargs).run()
