"""The control adapter as its own process: poses and robot state in, references out.

`ControlAdapter` subscribes to the pose stream (`pipevision stream`, through `PoseSubscriber`)
and to the robot state (`pipevision.io.stream.messages`), and on every new state runs what the
in-process loop (`pipevision.mission.loop.Trial.step`) runs on the controller's side: the
mission supervisor, the grasp target, and the kinematic control layer, whose TPIK 1 (vehicle)
runs every `vehicle_period_s` (0.1 s, 10 Hz) and TPIK 2 (arm) every state (0.02 s, 50 Hz) of
the plant's clock. It publishes `References` stamped with the state's time.

Faults: poses stale (none newer than `pose_max_age_s`) while the phase needs vision: the
references are zero (the vehicle and arm hold), and after `stale_abort_s` the supervisor
aborts safely ("poses_stale": gripper open, vehicle and ee rise). No state for longer than
`state_max_age_s`: nothing is published (the plant holds station on its own). Old, duplicated
or replayed messages are dropped by seq; a restarted publisher (new session) is accepted.

The world the controller knows (floor depth, survey goal, start pose for holding) is drawn from
the trial's condition and seed, as the plant draws it; the pipe comes only from the poses.
"""

from __future__ import annotations

import dataclasses
import json
import signal
import sys
import threading
import time
from collections import deque
from dataclasses import dataclass
from typing import Any, TextIO

import numpy as np

from pipevision.io.stream.messages import (
    REFS_TOPIC,
    STATE_TOPIC,
    MessagePublisher,
    MessageSubscriber,
    References,
    RobotState,
    SequenceGate,
    run_reporting,
)
from pipevision.io.stream.poses import PoseSubscriber
from pipevision.mission.conditions import MissionCondition
from pipevision.mission.loop import Trial, grasp_error
from pipevision.mission.perception import measurement_from_json
from pipevision.mission.supervisor import Observation
from pipevision.mission.trial import TrialConfig

VISION_PHASES = ("survey", "approach", "closing")


@dataclass(frozen=True)
class AdapterConfig:
    """Timing of the adapter's fault handling (wall-clock seconds)."""

    pose_max_age_s: float = 0.5  # poses older than this are stale: hold
    state_max_age_s: float = 0.2  # robot state older than this: publish nothing
    stale_abort_s: float = 3.0  # poses stale this long in a vision phase: safe abort
    first_pose_timeout_s: float = 30.0  # no pose at all this long after the first state: abort
    progress_s: float = 1.0  # a progress line every this many plant seconds


class ControlAdapter:
    """Supervisor + target + TPIK 1 / TPIK 2 between a pose stream, robot state and references.

    Args:
        poses: the pose publisher's endpoint (`pipevision stream --endpoint`).
        state: the robot state publisher's endpoint (`pipevision sim plant --bind`).
        bind: where to bind the references publisher.
        condition: the mission condition (as the plant's).
        trial: the trial configuration (seed, rates, timeouts; as the plant's).
        config: the adapter's fault timing.
    """

    def __init__(
        self,
        poses: str,
        state: str,
        bind: str,
        condition: str | MissionCondition,
        trial: TrialConfig | None = None,
        config: AdapterConfig | None = None,
    ) -> None:
        self.config = c = config if config is not None else AdapterConfig()
        tc = dataclasses.replace(trial if trial is not None else TrialConfig(), perception="truth")
        # the mission's controller side (supervisor, target, KCL, task context) lives in Trial
        self.mission = Trial(condition, tc)
        self.rig = self.mission.renderer.out_rig
        self.poses = PoseSubscriber(poses, max_age_s=c.pose_max_age_s)
        self.pose_gate = SequenceGate(c.pose_max_age_s)
        self.stop = False  # set by SIGTERM / SIGINT (`run_control`)
        self.state = MessageSubscriber(
            state, STATE_TOPIC, c.state_max_age_s, check=RobotState.from_json
        )
        self.pub = MessagePublisher(bind, REFS_TOPIC)
        self._nav: deque[tuple[int, np.ndarray]] = deque(maxlen=100)  # (stamp_ns, T_wv)
        self._t_stale: float | None = None  # wall time the poses went stale
        self._t_first_state: float | None = None
        self.n_steps = self.n_held = 0
        self._pose_ids = (0, 0)  # (stamp_ns, publish_ns) of the newest pose used
        self.latency: list[tuple[int, int, int]] = []  # (pose publish_ns, ref publish_ns, stamp)

    def _nav_at(self, stamp_ns: int) -> np.ndarray:
        """The navigation pose nearest in time to `stamp_ns` (the frame's)."""
        return min(self._nav, key=lambda e: abs(e[0] - stamp_ns))[1]

    def _take_poses(self) -> dict[str, Any] | None:
        """Feed every new pose to the grasp target; the last one accepted, or None."""
        m = self.mission
        last = None
        while (msg := self.poses.recv(0.001)) is not None:
            session = msg.data.get("session")
            if not isinstance(session, str) or not session:  # no order without one
                self.pose_gate.n_dropped += 1
                continue
            if not self.pose_gate.accept(session, msg.seq):
                continue
            meas = measurement_from_json(msg.data, msg.stamp_ns * 1e-9, self.rig)
            m.target.update(meas, self._nav_at(msg.stamp_ns))
            m.metrics.pair(meas.valid)
            last = msg.data
        return last

    def step(self, s: RobotState) -> References:
        """One control step at the state's time: the references to publish."""
        m, sup = self.mission, self.mission.sup
        t = s.stamp_ns * 1e-9
        self._nav.append((s.stamp_ns, s.T_world_vehicle))
        pose = self._take_poses() if self._nav else None
        T_wv, q = s.T_world_vehicle, s.q_arm
        c_est = m.model.configuration(q, T_wv)
        T_world_ee = m.model.kinematics(c_est).T("ee")
        goal = m.target.goal(T_wv, T_world_ee[:3, :3], t)
        if goal is not None:
            m._goal = goal  # else the last goal is held in world (dead reckoning)
        err, ang = (
            (np.inf, np.inf) if m._goal is None else grasp_error(T_world_ee, m._goal.T_world_grasp)
        )
        risen = float(m._z_lift - T_wv[2, 3]) if np.isfinite(m._z_lift) else 0.0
        before = sup.phase
        sup.step(
            Observation(
                t,
                m.target.valid,
                err,
                ang,
                s.gripper_current_A,
                s.q_gripper,
                q,
                risen,
                s.floor_contact,
            )
        )
        stale = self._stale_poses(t)
        if sup.phase != before:
            m._phase_changed(before, T_wv, T_world_ee)
            if sup.phase in ("lift", "abort"):
                m._T_lift_ee = T_world_ee
        if sup.action != m._action:
            m.actions.set_action(sup.action, t)
            m._action = sup.action
        out = m.kcl.step(c_est, m._context(T_wv, s.nu_vehicle, t), t)
        v = out.v_ref if m.cond.vehicle_controlled else np.zeros(6)
        qdot = out.qdot_ref
        if stale:
            v, qdot = np.zeros(6), np.zeros_like(qdot)
            self.n_held += 1
        m._v_sent = v
        m.metrics.control(sup.phase, qdot, s.nu_vehicle, s.nu_vehicle, v)
        self.n_steps += 1
        if pose is not None:
            self._pose_ids = (int(pose["stamp_ns"]), int(pose.get("publish_ns", 0)))
        refs = References(
            s.stamp_ns, qdot, v, sup.gripper_command, stale, "vehicle", *self._pose_ids
        )
        doc = self.pub.publish(refs.to_json())
        if pose is not None:
            self.latency.append(
                (int(pose.get("publish_ns", 0)), doc["publish_ns"], pose["stamp_ns"])
            )
        return refs

    def _stale_poses(self, t: float) -> bool:
        """Poses stale in a vision phase: hold; abort after stale_abort_s (or no first pose)."""
        c, sup = self.config, self.mission.sup
        now = time.monotonic()
        self._t_first_state = now if self._t_first_state is None else self._t_first_state
        if sup.phase not in VISION_PHASES:
            self._t_stale = None
            return False
        if self.pose_gate.last_ns is None:  # no pose yet: the vision process may still start
            if now - self._t_first_state > c.first_pose_timeout_s:
                sup.abort("poses_stale", t)
                return False
            return True
        if not self.pose_gate.stale():
            self._t_stale = None
            return False
        self._t_stale = now if self._t_stale is None else self._t_stale
        if now - self._t_stale > c.stale_abort_s:
            sup.abort("poses_stale", t)
            return False
        return True

    def run(
        self, progress: TextIO | None = None, max_wall_s: float | None = None
    ) -> dict[str, Any]:
        """Step on every new robot state until the supervisor is done; the summary.

        Progress and the summary go to `progress` as JSON lines (`{"progress": ...}`).
        """
        m, c = self.mission, self.config
        wall0 = time.monotonic()
        next_report = 0.0
        while not m.sup.done:
            if max_wall_s is not None and time.monotonic() - wall0 > max_wall_s:
                m.sup.abort("wall_timeout", m.sup.t_phase)
                break
            if self.stop:  # SIGTERM / SIGINT: the mission ends here, with its summary
                m.sup.abort("stopped", m.sup.t_phase)
                break
            docs = self.state.poll(0.05)
            if not docs:
                continue
            s = RobotState.from_json(docs[-1])
            self.step(s)
            t = s.stamp_ns * 1e-9
            if progress is not None and t >= next_report:
                next_report = t + c.progress_s
                line = {"progress": {"t": t, "phase": m.sup.phase, "pairs": m.metrics.n_pairs}}
                progress.write(json.dumps(line) + "\n")
                progress.flush()
        self.pub.publish(References(0, hold=True).to_json())
        return self.summary()

    def summary(self) -> dict[str, Any]:
        """Outcome and timing of the mission as the controller saw it."""
        sup = self.mission.sup
        lat = np.array([(r - p) * 1e-9 for p, r, _ in self.latency if p > 0] or [np.nan])
        return {
            "success": bool(sup.success),
            "reason": sup.reason,
            "t_detected_s": float(sup.t_detected),
            "t_close_s": float(sup.t_close),
            "t_grasped_s": float(sup.t_grasped),
            "t_end_s": float(sup.t_end),
            "steps": self.n_steps,
            "held_steps": self.n_held,
            "poses_accepted": self.pose_gate.n_accepted,
            "poses_dropped": self.pose_gate.n_dropped,
            "pose_to_ref_median_s": float(np.median(lat)),
            "pose_to_ref_p95_s": float(np.percentile(lat, 95)),
        }

    def close(self) -> None:
        """Close the sockets."""
        self.poses.close()
        self.state.close()
        self.pub.close()


def run_control(
    poses: str,
    state: str,
    bind: str,
    condition: str | MissionCondition,
    trial: TrialConfig | None = None,
    config: AdapterConfig | None = None,
    stream: TextIO | None = None,
    max_wall_s: float | None = None,
) -> dict[str, Any]:
    """`pipevision control`: run the adapter until the mission ends; prints JSON lines."""
    out = stream if stream is not None else sys.stdout
    adapter = ControlAdapter(poses, state, bind, condition, trial, config)

    def _stop(*_: object) -> None:
        adapter.stop = True

    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGTERM, _stop)
        signal.signal(signal.SIGINT, _stop)
    hello = {"refs": adapter.pub.endpoint}
    return run_reporting(out, hello, lambda: adapter.run(out, max_wall_s), adapter.close)
