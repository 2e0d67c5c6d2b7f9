"""Faults of the three-process control chain, on loopback, bounded in time, stopped by PID."""

from __future__ import annotations

import json
import os
import subprocess
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from pipevision.control.maris import Q_ARM_STOW
from pipevision.io.stream.messages import (
    REFS_TOPIC,
    STATE_TOPIC,
    MessagePublisher,
    MessageSubscriber,
    RobotState,
)
from pipevision.io.stream.poses import PosePublisher
from pipevision.mission.adapter import AdapterConfig, ControlAdapter
from pipevision.mission.conditions import DEFAULT_CONDITION
from pipevision.mission.trial import TrialConfig
from pipevision.runs.processes import free_endpoint, pipevision_command, stop_pid

SCALE = "0.125"
ROOT = Path(__file__).resolve().parents[1]


class Part:
    """A `python -m pipevision CMD...` subprocess (the public command) with its JSON lines."""

    def __init__(self, *args: str) -> None:
        env = dict(os.environ, PYTHONPATH=str(ROOT))
        cmd = pipevision_command(*args, "--scale", SCALE)
        self.proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, text=True, env=env)
        self.lines: list[dict] = []
        self._th = threading.Thread(target=self._read, daemon=True)
        self._th.start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for raw in self.proc.stdout:
            try:
                self.lines.append(json.loads(raw))
            except ValueError:
                pass

    def wait_for(self, key: str, timeout_s: float, pred=lambda v: True) -> dict | None:  # noqa: ANN001
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            for d in list(self.lines):
                if key in d and pred(d[key]):
                    return d[key]
            if self.proc.poll() is not None and not any(key in d for d in self.lines):
                time.sleep(0.2)
                return next((d[key] for d in self.lines if key in d and pred(d[key])), None)
            time.sleep(0.1)
        return None

    def stop(self) -> None:
        stop_pid(self.proc)
        self._th.join(3.0)


def _world_pose() -> np.ndarray:
    from pipevision.mission.conditions import mission_condition
    from pipevision.mission.world import draw_world
    from pipevision.robot import RobotModel

    rng = np.random.default_rng(np.random.SeedSequence([0, 1]))
    w = draw_world(
        rng, mission_condition(DEFAULT_CONDITION), TrialConfig().scenario, RobotModel.load()
    )
    return w.T_world_vehicle0


class FakeState:
    """Robot state at 50 Hz from a thread: the vehicle at rest at the start pose."""

    def __init__(self) -> None:
        self.pub = MessagePublisher("tcp://127.0.0.1:*", STATE_TOPIC)
        self.T = _world_pose()
        self.stop = threading.Event()
        self._th = threading.Thread(target=self._run, daemon=True)
        self._th.start()

    def _run(self) -> None:
        k = 0
        while not self.stop.wait(0.02):
            s = RobotState(k * 20_000_000, Q_ARM_STOW, self.T, np.zeros(6))
            self.pub.publish(s.to_json())
            k += 1

    def close(self) -> None:
        self.stop.set()
        self._th.join(2.0)
        self.pub.close()


def test_vision_stops_controller_holds_then_aborts() -> None:
    state = FakeState()
    poses = PosePublisher("tcp://127.0.0.1:*")
    refs = free_endpoint()
    ctrl = Part(
        "control", "--poses", poses.endpoint, "--state", state.pub.endpoint, "--bind", refs,
        "--stale-abort", "1.5",
    )  # fmt: skip
    try:
        assert ctrl.wait_for("refs", 60.0) is not None, "controller did not start"
        sub = MessageSubscriber(refs, REFS_TOPIC)  # one subscriber: no slow joins in a window
        t0 = time.monotonic()
        k, live = 0, False

        def flow() -> list[dict]:  # one pose (no pipe in view), then the references that came
            nonlocal k
            poses.publish({"detected": False}, k * 100_000_000, k)
            k += 1
            return sub.poll(0.1)

        # poses flowing for 2 s, and until the controller has taken one (a reference that does
        # not hold: on a loaded machine its subscription can join late, and in a fresh clone it
        # first compiles its kernels, 40-80 s at load 6; 150 s at most)
        while (time.monotonic() - t0 < 2.0 or not live) and time.monotonic() - t0 < 150.0:
            live |= any(not d["hold"] for d in flow())
        before: list[dict] = []
        t1 = time.monotonic()
        # the window checked: poses fresh, nothing held; 0.5 s, longer until a reference came
        # (a controller still compiling a kernel on a loaded, fresh machine sends none for a while)
        while time.monotonic() - t1 < 0.5 or (not before and time.monotonic() - t1 < 60.0):
            before += flow()
        poses.close()  # the vision stream stops
        after: list[dict] = []
        t2 = time.monotonic()
        while time.monotonic() - t2 < 1.2:  # stale after 0.5 s, abort 1.5 s later
            after += sub.poll(0.05)
        sub.close()
        summary = ctrl.wait_for("summary", 30.0)
    finally:
        ctrl.stop()
        state.close()
    assert before and not any(d["hold"] for d in before)
    held = [d for d in after if d["hold"]]
    assert held, "the controller never held after the poses stopped"
    assert all(not np.any(d["nu_vehicle_ref"]) and not np.any(d["qdot_arm_ref"]) for d in held)
    assert summary is not None and not summary["success"]
    assert summary["reason"] == "poses_stale"
    assert summary["held_steps"] > 10


@pytest.mark.slow
def test_controller_dies_plant_keeps_station_and_late_joiner_takes_over() -> None:
    state, truth, refs = free_endpoint(), free_endpoint(), free_endpoint()
    plant = Part(
        "sim", "plant", "--bind", state, "--refs", refs, "--truth-poses", truth, "--rate", "1"
    )
    ctrl: Part | None = None
    try:
        assert plant.wait_for("state", 60.0) is not None
        time.sleep(2.0)  # no controller yet: the plant holds station on zero references
        ctrl = Part("control", "--poses", truth, "--state", state, "--bind", refs)  # joins late
        p = ctrl.wait_for("progress", 90.0, lambda v: v["phase"] == "approach")
        assert p is not None, f"late controller never reached the approach: {ctrl.lines[-3:]}"
        os.kill(ctrl.proc.pid, 9)  # the controller dies
        ctrl.proc.wait(5.0)
        time.sleep(1.0)
        plant.stop()  # SIGTERM: the plant prints its summary
        summary = plant.wait_for("summary", 10.0)
    finally:
        if ctrl is not None:
            ctrl.stop()
        plant.stop()
    assert summary is not None
    assert summary["refs_accepted"] > 50  # the late joiner drove the plant
    # zero references twice: before the controller joined (t 0) and after it died
    assert len(summary["t_zeroed_s"]) >= 2 and summary["t_zeroed_s"][0] == 0.0
    # zero references once the references are 0.2 s old (max age), at the next plant step
    # (a step renders a pair: tens of ms, more on a loaded machine)
    delays = summary["zero_delays_s"]
    assert delays and 0.2 <= min(delays) and max(delays) < 0.2 + 0.15


def test_adapter_drops_replayed_poses_and_accepts_a_restart() -> None:
    state = free_endpoint()
    pub = PosePublisher("tcp://127.0.0.1:*", heartbeat_s=0.02)
    a = ControlAdapter(pub.endpoint, state, "tcp://127.0.0.1:*", DEFAULT_CONDITION,
                       TrialConfig(image_scale=0.125), AdapterConfig())  # fmt: skip
    T = _world_pose()
    k = [0]

    def step_until(n: int, timeout_s: float = 5.0) -> None:
        deadline = time.monotonic() + timeout_s
        while a.pose_gate.n_accepted + a.pose_gate.n_dropped < n and time.monotonic() < deadline:
            a.step(RobotState(k[0] * 20_000_000, Q_ARM_STOW, T, np.zeros(6)))
            k[0] += 1
            time.sleep(0.01)

    try:
        assert a.poses.wait_ready(5.0)
        for seq in (0, 1, 2, 1, 2, 0, 3):  # duplicates and out of order
            pub.publish({"detected": False}, seq * 100_000_000, seq)
        step_until(7)
        assert (a.pose_gate.n_accepted, a.pose_gate.n_dropped) == (4, 3)
        endpoint, old = pub.endpoint, pub.session
        pub.close()  # the vision stream restarts: seq back at 0, a new session
        time.sleep(0.3)
        pub = PosePublisher(endpoint, heartbeat_s=0.02)
        assert pub.session != old
        deadline = time.monotonic() + 5.0
        while a.pose_gate.n_sessions < 2 and time.monotonic() < deadline:
            pub.publish({"detected": False}, 0, 0)
            step_until(a.pose_gate.n_accepted + a.pose_gate.n_dropped + 1, 0.1)
        assert a.pose_gate.n_sessions == 2 and a.pose_gate.session == pub.session
        assert a.pose_gate.last_seq == 0
    finally:
        a.close()
        pub.close()
