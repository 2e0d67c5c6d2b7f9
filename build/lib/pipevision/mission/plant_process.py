"""`pipevision sim plant`: the simulated vehicle, arm and renderer as a process.

Every arm period (0.02 s of plant time) the process publishes the robot state
(`pipevision.io.stream.messages.RobotState`, topic `state`), every vision period (0.1 s) the
rendered stereo pair (topic `frame`, read by `pipevision stream sim:ENDPOINT`), both on `bind`,
and applies the newest references received from `refs`. References older than `refs_max_age_s`
(0.2 s of wall time: the controller died or stalled) are replaced by zero references: the
vehicle DCL holds station on its velocity loop and the arm stops; the gripper holds.

Plant time runs at `rate` times wall time (1.0: real time; the demo runs slower so that vision
and control keep up on a loaded machine). The world (pool, pipe, start, current) is drawn from
the condition and seed as in the in-process loop (`pipevision.mission.loop.Trial`), whose
plant, renderer, contact geometry and arm coupling this process runs.
"""

from __future__ import annotations

import dataclasses
import signal
import sys
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from pipevision.io.stream.frames import publish_frame
from pipevision.io.stream.messages import (
    REFS_TOPIC,
    STATE_TOPIC,
    MessagePublisher,
    MessageSubscriber,
    References,
    RobotState,
    run_reporting,
)
from pipevision.io.stream.poses import PosePublisher
from pipevision.mission.conditions import MissionCondition
from pipevision.mission.loop import Trial, nav_pose, pipe_at, true_pose
from pipevision.mission.metrics import ee_axis_error
from pipevision.mission.trial import TrialConfig
from pipevision.sim.render.scene import Scene
from pipevision.vision.frame import StereoFrame


@dataclass(frozen=True)
class PlantProcessConfig:
    """Pacing and fault handling of the plant process."""

    rate: float = 1.0  # plant seconds per wall second
    refs_max_age_s: float = 0.2  # references older than this (wall) are replaced by zero
    duration_s: float = 600.0  # stop after this much plant time [s]


class PlantProcess:
    """The plant and renderer of one trial, driven by references over ZeroMQ.

    Args:
        bind: where to bind the state and frame publisher.
        refs: the controller's references endpoint.
        condition: the mission condition.
        trial: the trial configuration (seed, image scale, rates).
        config: pacing and staleness.
        truth_poses: also publish `TruthPerception` poses on this endpoint (tests where the
            vision process is not the point), or None.
    """

    def __init__(
        self,
        bind: str,
        refs: str,
        condition: str | MissionCondition,
        trial: TrialConfig | None = None,
        config: PlantProcessConfig | None = None,
        truth_poses: str | None = None,
    ) -> None:
        self.config = config if config is not None else PlantProcessConfig()
        tc = dataclasses.replace(trial if trial is not None else TrialConfig(), perception="truth")
        self.sim = Trial(condition, tc)
        self.pub = MessagePublisher(bind, STATE_TOPIC)
        self.refs = MessageSubscriber(
            refs, REFS_TOPIC, self.config.refs_max_age_s, check=References.from_json
        )
        self.poses = None if truth_poses is None else PosePublisher(truth_poses)
        self.ref = References(0)
        self.n_stale_steps = 0
        self.t_stale_since: float | None = None  # plant time the references went stale
        self.t_zeroed: list[float] = []  # plant times at which zero references began
        self.zero_delays_s: list[float] = []  # wall time from the last reference to zeroing
        self.closure: tuple[float, float] | None = None  # true (ee error [m], angle [rad])
        self.t_close = float("nan")
        self._gripper_cmd = 0
        self.stop = False
        self._render_ns: dict[int, int] = {}  # stamp_ns -> time.time_ns() of recent renders
        self._last_pose_stamp = 0
        #: (rendered, pose published, reference published, applied) time.time_ns() per pose
        self.chain: list[tuple[int, int, int, int]] = []

    def _render(self, k: int, step: int) -> None:
        """Render and publish frame `k` at arm step `step` (its noise seeded as in-process)."""
        s, plant = self.sim, self.sim.plant
        T_wv = true_pose(plant)
        scene = Scene(
            s.world.floor,
            (pipe_at(s.T_world_pipe, s.world.pipe),),
            T_world_vehicle=T_wv,
            q_arm=plant.arm.q.copy(),
            q_fingers=plant.gripper.angle_rad,
        )
        pair = s.renderer.render(scene, seed=s.config.seed * 1_000_003 + step)
        render_ns = time.time_ns()
        T_wv_est = nav_pose(plant)
        R_world_cam = T_wv_est[:3, :3] @ s.robot.T_vehicle_cam[:3, :3]
        g_cam = R_world_cam.T @ np.array([0.0, 0.0, 1.0])
        stamp = round(plant.t_s * 1e9)
        T_world_cam = T_wv_est @ s.robot.T_vehicle_cam  # odometry, as the in-process loop's
        frame = StereoFrame(
            pair.left, pair.right, stamp, plant.arm.q.copy(), g_cam, seq=k, T_world_cam=T_world_cam
        )
        publish_frame(self.pub, frame, render_ns)
        self._render_ns[stamp] = render_ns
        while len(self._render_ns) > 100:
            self._render_ns.pop(next(iter(self._render_ns)))
        if self.poses is not None:
            m = s.perception.measure(pair, plant.t_s, plant.arm.q, g_cam)
            result = {
                "detected": m.valid,
                "T_cam_pipe": m.T_cam_pipe,
                "axis_point": m.axis_point,
                "axis_dir": m.axis_dir,
                "end_point": m.end_point,
            }
            self.poses.publish(result, stamp, k)

    def _apply(self) -> tuple[np.ndarray, np.ndarray]:
        """The newest references, or zero ones when they are stale (station keeping)."""
        docs = self.refs.poll(0.0)
        if docs:
            self.ref = References.from_json(docs[-1])
            self._chain(docs[-1])
        t = self.sim.plant.t_s
        if self.refs.stale():
            self.n_stale_steps += 1
            if self.t_stale_since is None:
                self.t_stale_since = t
                self.t_zeroed.append(t)
                if self.refs.last is not None:
                    self.zero_delays_s.append((time.time_ns() - self.refs.last_received_ns) * 1e-9)
            return np.zeros(6), np.zeros(7)
        self.t_stale_since = None
        self._gripper_cmd = self.ref.gripper_cmd
        return self.ref.nu_vehicle_ref, self.ref.qdot_arm_ref

    def _chain(self, doc: dict[str, Any]) -> None:
        """Record the latency chain of the first reference computed from a new pose."""
        stamp = self.ref.pose_stamp_ns
        if stamp == self._last_pose_stamp or stamp not in self._render_ns:
            return
        self._last_pose_stamp = stamp
        self.chain.append(
            (self._render_ns[stamp], self.ref.pose_publish_ns, doc["publish_ns"], time.time_ns())
        )

    def step(self, k: int) -> None:
        """One arm period: publish state (and a frame), apply references, advance the plant."""
        s, plant = self.sim, self.sim.plant
        dt = s.config.arm_period_s
        meas = plant.measurements()
        c_true = s.model.configuration(plant.arm.q, true_pose(plant))
        T_world_ee = s.model.kinematics(c_true).T("ee")
        # the contact geometry computes the fingers' contact while they close (`sup` mirrors
        # the gripper command: Trial._gripper reads the phase)
        s.sup.phase = "closing" if self._gripper_cmd == 1 else "plant"
        floor = s._gripper(T_world_ee)
        state = RobotState(
            stamp_ns=round(plant.t_s * 1e9),
            q_arm=meas.q,
            T_world_vehicle=nav_pose(plant),
            nu_vehicle=meas.nu_feedback,
            q_gripper=plant.gripper.motor_angle_rad,
            gripper_current_A=meas.gripper_current_A,
            floor_contact=floor,
        )
        self.pub.publish(state.to_json())
        every = round(s.config.vision_period_s / dt)
        if k % every == 0:
            self._render(k // every, k)
        v, qdot = self._apply()
        if self._gripper_cmd == 1 and self.closure is None:
            self.closure = ee_axis_error(T_world_ee, s.T_world_pipe, s.world.pipe.length_m)
            self.t_close = plant.t_s
        plant.gripper.set_command(self._gripper_cmd)
        if s.config.arm_coupling and k % 5 == 0:
            plant.set_arm_coupling(s._coupling(c_true))
        plant.step(v, qdot, dt)

    def run(self) -> dict[str, Any]:
        """Step, paced at `rate`, until `stop` is set (SIGTERM) or `duration_s`; the summary."""
        c, dt = self.config, self.sim.config.arm_period_s
        wall0, k = time.monotonic(), 0
        while not self.stop and k * dt < c.duration_s:
            self.step(k)
            k += 1
            wait = wall0 + k * dt / c.rate - time.monotonic()
            if wait > 0:
                time.sleep(wait)
        return self.summary()

    def summary(self) -> dict[str, Any]:
        """What the plant saw: closure error (truth), time, station keeping."""
        e, a = self.closure if self.closure is not None else (float("nan"), float("nan"))
        return {
            "t_s": self.sim.plant.t_s,
            "ee_error_m": e,
            "ee_angle_rad": a,
            "t_close_s": self.t_close,
            "stale_steps": self.n_stale_steps,
            "t_zeroed_s": self.t_zeroed,
            "zero_delays_s": self.zero_delays_s,
            "refs_accepted": self.refs.gate.n_accepted,
            "refs_dropped": self.refs.gate.n_dropped,
            "held": self.sim._T_ee_pipe_held is not None,
            "latency": latency_table(self.chain),
            "chain_ns": [list(c) for c in self.chain],  # (rendered, pose, reference, applied)
        }

    def close(self) -> None:
        """Close the sockets."""
        self.pub.close()
        self.refs.close()
        if self.poses is not None:
            self.poses.close()


def run_plant(
    bind: str,
    refs: str,
    condition: str | MissionCondition,
    trial: TrialConfig | None = None,
    config: PlantProcessConfig | None = None,
    truth_poses: str | None = None,
    stream: TextIO | None = None,
) -> dict[str, Any]:
    """`pipevision sim plant`: run until SIGTERM/SIGINT or the duration; prints JSON lines."""
    out = stream if stream is not None else sys.stdout
    proc = PlantProcess(bind, refs, condition, trial, config, truth_poses)

    def _stop(*_: object) -> None:
        proc.stop = True

    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGTERM, _stop)
        signal.signal(signal.SIGINT, _stop)
    return run_reporting(out, {"state": proc.pub.endpoint}, proc.run, proc.close)


LINKS = ("render_to_pose", "pose_to_ref", "ref_to_applied", "render_to_applied")


def link_latencies(chain: Sequence[Sequence[int]]) -> dict[str, np.ndarray]:
    """Each link's latency [ns] per pose (`LINKS`), from (rendered, pose, reference, applied)."""
    a = np.asarray(chain, dtype=np.int64).reshape(-1, 4)
    return {
        LINKS[0]: a[:, 1] - a[:, 0],
        LINKS[1]: a[:, 2] - a[:, 1],
        LINKS[2]: a[:, 3] - a[:, 2],
        LINKS[3]: a[:, 3] - a[:, 0],
    }


def latency_table(chain: Sequence[Sequence[int]]) -> dict[str, list[float]]:
    """Median and p95 [s] of each link of (rendered, pose, reference, applied) stamps [ns]."""
    if not chain:
        return {}
    return {
        k: [float(np.median(v)) * 1e-9, float(np.percentile(v, 95)) * 1e-9, len(v)]
        for k, v in link_latencies(chain).items()
    }


def record_latency(chain: Sequence[Sequence[int]], path: str | Path) -> Path:
    """A rerun recording of each link's latency [ms] per pose, on the `rendered` timeline.

    `chain`: the (rendered, pose published, reference published, applied) wall stamps [ns] of
    each pose (`PlantProcess.chain`); the time series are `latency/<link>` (`LINKS`).
    """
    import rerun as rr

    path = Path(path)
    rec = rr.RecordingStream("pipevision_processes")
    rec.save(str(path))
    links = link_latencies(chain)
    for i, (rendered, *_) in enumerate(chain):
        rec.set_time("rendered", duration=np.timedelta64(int(rendered) - int(chain[0][0]), "ns"))
        for name, ns in links.items():
            rec.log(f"latency/{name}", rr.Scalars(float(ns[i]) * 1e-6))
    rec.flush()
    rec.disconnect()
    return path
