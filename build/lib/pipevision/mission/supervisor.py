"""The mission supervisor of paper III-A: survey, grasp, transport; timeouts and a safe abort.

    survey --(pipe first detected: a valid track)--> approach   (action "grasp")
    approach --(estimated ee error small for settle_s)--> closing   (fingers close)
    closing --(motor current high, motor short of its end stop)--> lift
    lift --(vehicle risen by lift_m)--> transport
    transport --(arm at the transport posture)--> done: success

In the `sequential` control scheme the approach is preceded by a station phase:

    survey --(detection)--> station --(vehicle on its station for settle_s)--> approach

The pipe rests a few cm above the floor, and the arm's way to the transport posture passes
below the grasp height, so the vehicle first rises and the end-effector with it (action
"lift": `LIFT`, added to the MARIS hierarchy by `mission_actions`). Any phase may instead end in
`abort`: the gripper opens and the vehicle and the gripper rise (action "lift"), and after
`abort_s` the trial ends with the reason. The supervisor only decides; `loop.py` applies it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipevision.control import Action, ActionManager, MarisTaskGains, UvmsModel, maris_actions
from pipevision.mission.trial import TrialConfig

#: Vehicle and end-effector rise together (the ee goal is lifted with the vehicle's), after the
#: grasp and in the safe abort.
LIFT = Action.of(
    "lift",
    "joint_limits",
    "manipulability",
    "ee_position",
    "ee_orientation",
    "vehicle_position",
    "vehicle_heading",
    "arm_shape",
)


#: Task gains of the mission. The preferred-shape task is slowed from 0.3 to 0.1 /s: in TPIK 1 it
#: moves the vehicle (so that the arm can take its shape with the ee held on the pipe), and
#: through the vehicle's lag at 0.3 /s that motion and the arm's compensation of it oscillate
#: (about 1 Hz, vehicle yaw rate +-0.2 rad/s, shoulder at its speed limit: see docs/mission.md).
MISSION_GAINS = MarisTaskGains(arm_shape=0.1)


def mission_actions(model: UvmsModel, gains: MarisTaskGains | None = None) -> ActionManager:
    """The MARIS hierarchy and actions (survey, grasp, transport) plus `LIFT`."""
    base = maris_actions(model, gains if gains is not None else MISSION_GAINS)
    return ActionManager(base.levels, (*base.actions.values(), LIFT), base.transition_time)


#: Action run in each phase (names of `pipevision.control.maris_actions`).
PHASE_ACTION = {
    "survey": "survey",
    "station": "station",
    "approach": "grasp",
    "closing": "grasp",
    "lift": "lift",
    "transport": "transport",
    "abort": "lift",
    "done": "lift",
}


@dataclass(frozen=True)
class Observation:
    """What the supervisor looks at, at one control step."""

    t_s: float
    track_valid: bool  # the pipe track is confirmed
    ee_error_m: float  # estimated ee-to-goal distance (inf without a goal) [m]
    ee_angle_rad: float  # estimated ee-to-goal rotation angle [rad]
    gripper_current_A: float  # motor current reading
    gripper_motor_rad: float  # motor encoder, in finger-angle units [rad]
    q_arm: np.ndarray  # (7,) joint encoders [rad]
    risen_m: float  # how far the vehicle rose since the lift began (navigation depth) [m]
    floor_contact: bool  # the wrist force sensor feels the floor
    station_error_m: float = np.inf  # sequential: navigation distance to the station [m]
    station_heading_rad: float = np.inf  # ... and heading error to it [rad]


@dataclass(frozen=True)
class SupervisorConfig:
    """Gripper thresholds of the supervisor (the rest comes from `TrialConfig`)."""

    grasp_current_A: float = 1.0  # a held pipe winds the transmission up to the 1.5 A stall
    current_hold_s: float = 0.1  # the current must stay high this long
    end_stop_rad: float = 1.15  # motor this far closed: the fingers met nothing
    q_transport: tuple[float, ...] = (0.0, 0.6, -1.6, 0.0, 1.0, 0.0, 0.0)  # Q_ARM_TRANSPORT


class MissionSupervisor:
    """Phase machine of one trial."""

    def __init__(self, config: TrialConfig, sup: SupervisorConfig | None = None) -> None:
        self.config = config
        self.sup = sup if sup is not None else SupervisorConfig()
        self.phase = "survey"
        self.reason = ""
        self.success = False
        self.t_phase = 0.0
        self.t_detected = np.nan
        self.t_close = np.nan
        self.t_grasped = np.nan
        self.t_end = np.nan
        self._t_ok: float | None = None  # since when the ee error (or station error) is small
        self.t_station = np.nan  # sequential: the vehicle holds its station from here
        self._t_current: float | None = None  # since when the current is high
        self._t_valid = 0.0  # last time the track was valid
        self.gripper_command = 0

    @property
    def action(self) -> str:
        """The action of the current phase."""
        return PHASE_ACTION[self.phase]

    @property
    def done(self) -> bool:
        """The trial is over."""
        return self.phase == "done"

    def _enter(self, phase: str, t: float) -> None:
        self.phase, self.t_phase = phase, t

    def abort(self, reason: str, t: float) -> None:
        """Safe abort: open the gripper, hold the vehicle, fold the arm; end after abort_s."""
        if self.phase in ("abort", "done"):
            return
        self.reason = reason
        self.gripper_command = -1
        self._enter("abort", t)

    def step(self, obs: Observation) -> None:
        """Advance the phase machine with one observation."""
        c, t = self.config, obs.t_s
        if obs.track_valid:
            self._t_valid = t
        if obs.floor_contact and self.phase not in ("abort", "done"):
            self.abort("floor_contact", t)
        elapsed = t - self.t_phase
        if self.phase == "survey":
            if obs.track_valid:
                self.t_detected = t
                self._enter("station" if c.scheme == "sequential" else "approach", t)
            elif elapsed > c.survey_timeout_s:
                self.abort("not_detected", t)
        elif self.phase == "station":
            self._station(obs)
        elif self.phase == "approach":
            self._approach(obs)
        elif self.phase == "closing":
            self._closing(obs)
        elif self.phase == "lift":
            if obs.risen_m >= 0.9 * c.lift_m or elapsed > c.lift_timeout_s:
                self._enter("transport", t)
        elif self.phase == "transport":
            q_err = np.max(np.abs(np.asarray(obs.q_arm) - np.asarray(self.sup.q_transport)))
            if q_err < c.transport_tolerance_rad:
                self.success = True
                self.t_end = t
                self._enter("done", t)
            elif elapsed > c.transport_timeout_s:
                self.abort("transport_timeout", t)
        elif self.phase == "abort" and elapsed > c.abort_s:
            self.t_end = t
            self._enter("done", t)

    def _timed_out(self, t: float) -> bool:
        """Abort on the grasp timeout or a track lost for too long; True if it did."""
        c = self.config
        if t - self.t_detected > c.grasp_timeout_s:
            self.abort("grasp_timeout", t)
        elif t - self._t_valid > c.lost_timeout_s:
            self.abort("target_lost", t)
        return self.phase == "abort"

    def _settled(self, ok: bool, t: float) -> bool:
        """`ok` has held for settle_s up to time t [s] (the clock restarts when it does not)."""
        if not ok:
            self._t_ok = None
            return False
        self._t_ok = t if self._t_ok is None else self._t_ok
        if t - self._t_ok < self.config.settle_s:
            return False
        self._t_ok = None
        return True

    def _station(self, obs: Observation) -> None:
        c, t = self.config, obs.t_s
        if self._timed_out(t):
            return
        ok = (
            obs.station_error_m < c.station_position_m
            and obs.station_heading_rad < c.station_heading_rad
        )
        if self._settled(ok, t):
            self.t_station = t
            self._enter("approach", t)

    def _approach(self, obs: Observation) -> None:
        c, t = self.config, obs.t_s
        if self._timed_out(t):
            return
        ok = obs.ee_error_m < c.close_position_m and obs.ee_angle_rad < c.close_angle_rad
        if self._settled(ok, t):
            self.t_close = t
            self.gripper_command = 1
            self._enter("closing", t)

    def _closing(self, obs: Observation) -> None:
        c, s, t = self.config, self.sup, obs.t_s
        if obs.gripper_motor_rad >= s.end_stop_rad:
            self.abort("empty_grasp", t)
            return
        if obs.gripper_current_A >= s.grasp_current_A:
            self._t_current = t if self._t_current is None else self._t_current
            if t - self._t_current >= s.current_hold_s:
                self.t_grasped = t
                self.gripper_command = 0  # the worm gear holds the grasp
                if c.end_at_grasp:  # no lift and transport: the grasp is the success
                    self.success, self.t_end = True, t
                    self._enter("done", t)
                else:
                    self._enter("lift", t)
                return
        else:
            self._t_current = None
        if t - self.t_phase > c.close_timeout_s or t - self.t_detected > c.grasp_timeout_s:
            self.abort("grasp_timeout", t)
