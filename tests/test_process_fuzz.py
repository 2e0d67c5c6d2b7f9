"""Hostile senders on loopback against the real receiving processes (issue 28, part 1).

`pipevision sim plant` and `pipevision control` run as the user starts them, in processes of
their own; this test plays the other end of their links, sending thousands of generated
messages (random bytes, broken JSON, a valid message with one field spoiled by NaN, 1e300, a
string, a list...) among valid ones, a few ms apart. Each process must stay alive, publish
only messages that pass the contract with finite numbers, and end on SIGTERM with its summary
(valid JSON) and no internal error.
"""

from __future__ import annotations

import json
import math
import re
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import zmq
from test_message_fuzz import _garbage, _pose_doc, _refs_doc, _state_doc

from pipevision.io.stream.contract import check_pose
from pipevision.io.stream.frames import FRAME_TOPIC
from pipevision.io.stream.messages import REFS_TOPIC, STATE_TOPIC, References, RobotState
from pipevision.io.stream.poses import POSE_TOPIC

pytestmark = pytest.mark.slow
PV = [sys.executable, "-m", "pipevision"]
N_HOSTILE = 1500


def _finite(doc: object) -> bool:
    """True when every number in a JSON document is finite."""
    if isinstance(doc, dict):
        return all(_finite(v) for v in doc.values())
    if isinstance(doc, list):
        return all(_finite(v) for v in doc)
    return not isinstance(doc, float) or math.isfinite(doc)


def _start(argv: list[str]) -> tuple[subprocess.Popen, dict]:
    """The process and its first JSON line (the endpoint it bound)."""
    proc = subprocess.Popen(PV + argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert proc.stdout is not None
    line = proc.stdout.readline()
    if not line:
        pytest.fail(f"{argv[:2]} did not start: {proc.stderr.read() if proc.stderr else ''}")
    return proc, json.loads(line)


def _stop(proc: subprocess.Popen) -> tuple[dict, str]:
    """SIGTERM, then the summary line and stderr."""
    proc.send_signal(signal.SIGTERM)
    out, err = proc.communicate(timeout=60)
    lines = [json.loads(x) for x in out.splitlines() if x.strip()]  # NaN would fail here
    summaries = [x["summary"] for x in lines if "summary" in x]
    assert summaries, f"no summary; stderr: {err[-2000:]}"
    assert "internal error" not in err and "Traceback" not in err, err[-2000:]
    return summaries[-1], err


def _listen(ctx: zmq.Context, endpoint: str, topic: bytes) -> zmq.Socket:
    sub = ctx.socket(zmq.SUB)
    sub.setsockopt(zmq.SUBSCRIBE, topic)
    sub.connect(endpoint)
    return sub


def _drain(sub: zmq.Socket, topic: bytes, into: list[dict], wait_ms: int = 0) -> None:
    while sub.poll(wait_ms):
        wait_ms = 0
        msg = sub.recv()
        if msg.startswith(topic):
            into.append(json.loads(msg[len(topic) :]))


def _hostile(pub: zmq.Socket, topic: bytes, good: dict, rng: np.random.Generator, seq: int):
    """N_HOSTILE messages, every 50th a valid one (seq rising); returns the next seq."""
    for i in range(N_HOSTILE):
        if i % 50 == 0:
            seq += 1
            pub.send(topic + json.dumps({**good, "seq": seq}).encode())
        else:
            pub.send(topic + _garbage(rng, {**good, "seq": seq + 1}))
        time.sleep(0.002)  # a receiver that keeps only the newest (CONFLATE) still sees many
    return seq


def test_the_plant_process_survives_hostile_references():
    ctx = zmq.Context.instance()
    refs = ctx.socket(zmq.PUB)
    port = refs.bind_to_random_port("tcp://127.0.0.1")
    proc, hello = _start([
        "sim", "plant", "--bind", "tcp://127.0.0.1:*", "--refs", f"tcp://127.0.0.1:{port}",
        "--scale", "0.125", "--duration", "120", "--rate", "0.5",
    ])  # fmt: skip
    states: list[dict] = []
    sub = _listen(ctx, hello["state"], STATE_TOPIC)
    try:
        _drain(sub, STATE_TOPIC, states, wait_ms=60_000)
        assert states, "the plant published no state"
        good = {**_refs_doc(), "session": "fuzz"}
        seq = 0
        for _ in range(50):  # the slow joiner: valid references until the plant has them
            seq += 1
            refs.send(REFS_TOPIC + json.dumps({**good, "seq": seq}).encode())
            time.sleep(0.02)
        seq = _hostile(refs, REFS_TOPIC, good, np.random.default_rng(0), seq)
        time.sleep(0.5)
        _drain(sub, STATE_TOPIC, states, wait_ms=100)
        assert proc.poll() is None, "the plant died"
        summary, _ = _stop(proc)
    finally:
        if proc.poll() is None:
            proc.kill()
        sub.close(0)
        refs.close(0)
    for doc in states:
        RobotState.from_json(doc)  # the contract's own check
        assert _finite(doc)
    assert summary["refs_dropped"] >= 20  # (the plant reads the newest message each step)
    assert summary["refs_accepted"] >= 1


def test_the_control_process_survives_hostile_poses_and_states():
    ctx = zmq.Context.instance()
    poses, state = ctx.socket(zmq.PUB), ctx.socket(zmq.PUB)
    p_port = poses.bind_to_random_port("tcp://127.0.0.1")
    s_port = state.bind_to_random_port("tcp://127.0.0.1")
    proc, hello = _start([
        "control", "--poses", f"tcp://127.0.0.1:{p_port}", "--state",
        f"tcp://127.0.0.1:{s_port}", "--bind", "tcp://127.0.0.1:*", "--scale", "0.125",
    ])  # fmt: skip
    out: list[dict] = []
    sub = _listen(ctx, hello["refs"], REFS_TOPIC)
    try:
        good_state = {**_state_doc(), "session": "fuzz"}
        good_pose = {**_pose_doc(), "session": "fuzz"}
        seq = 0
        for _ in range(100):  # until the controller answers with references
            seq += 1
            state.send(STATE_TOPIC + json.dumps({**good_state, "seq": seq}).encode())
            poses.send(POSE_TOPIC + json.dumps({**good_pose, "seq": seq}).encode())
            _drain(sub, REFS_TOPIC, out, wait_ms=50)
        rng = np.random.default_rng(1)
        seq = _hostile(state, STATE_TOPIC, good_state, rng, seq)
        _hostile(poses, POSE_TOPIC, good_pose, rng, seq)
        time.sleep(0.5)
        _drain(sub, REFS_TOPIC, out, wait_ms=100)
        assert proc.poll() is None, "the controller died"
        _stop(proc)
    finally:
        if proc.poll() is None:
            proc.kill()
        sub.close(0)
        poses.close(0)
        state.close(0)
    assert out, "the controller published no references"
    for doc in out:
        References.from_json(doc)
        assert _finite(doc)
    check_pose(good_pose)  # (the valid pose the test sends is one)


def _free_port() -> int:
    sock = zmq.Context.instance().socket(zmq.PUB)
    port = sock.bind_to_random_port("tcp://127.0.0.1")
    sock.close(0)
    return port


def test_the_stream_of_a_sim_source_survives_hostile_frames():
    """`pipevision stream sim:EP` (the vision process of the grasp) fed frames of every wrong
    kind among valid ones: it streams on, publishes only contract-valid poses, and ends by its
    idle timeout with exit 0, the valid frames counted."""
    ctx = zmq.Context.instance()
    frames = ctx.socket(zmq.PUB)
    port = frames.bind_to_random_port("tcp://127.0.0.1")
    out_port = _free_port()
    proc = subprocess.Popen(
        PV + ["stream", f"sim:tcp://127.0.0.1:{port}", "--scale", "0.125", "--endpoint",
              f"tcp://127.0.0.1:{out_port}", "--idle-timeout", "6", "--start-delay", "0"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    poses = _listen(ctx, f"tcp://127.0.0.1:{out_port}", POSE_TOPIC)
    h, w = 120, 162  # the 0.125-scaled cameras
    rng = np.random.default_rng(2)
    good = {"stamp_ns": 1, "frame_id": "cam", "shape": [h, w, 3], "q_arm": [0.0] * 7,
            "gravity_cam": [0.0, 0.6, 0.8], "T_world_cam": np.eye(4).tolist(), "render_ns": 1,
            "session": "fuzz"}  # fmt: skip
    images = rng.integers(0, 255, 2 * h * w * 3, dtype=np.uint8).tobytes()
    got: list[dict] = []

    def frame(doc: dict, payload: bytes) -> bytes:
        return (
            FRAME_TOPIC
            + json.dumps({**doc, "publish_ns": time.time_ns()}).encode()
            + (b"\n" + payload if payload else b"")
        )

    try:
        seq, n_valid = 0, 0
        deadline = time.monotonic() + 60.0
        while not got and time.monotonic() < deadline:  # until the stream answers
            seq += 1
            frames.send(frame({**good, "seq": seq, "stamp_ns": seq * 10**8}, images))
            n_valid += 1
            _drain(poses, POSE_TOPIC, got, wait_ms=200)
        assert got, f"the stream published nothing: {proc.stderr.read() if proc.poll() else ''}"
        for i in range(300):
            if i % 10 == 0:
                seq += 1
                frames.send(frame({**good, "seq": seq, "stamp_ns": seq * 10**8}, images))
                n_valid += 1
            else:
                body = _garbage(rng, {**good, "seq": seq + 1, "publish_ns": time.time_ns()})
                cut = images[: int(rng.integers(0, len(images)))] if i % 2 else images
                frames.send(FRAME_TOPIC + body + b"\n" + cut)
            time.sleep(0.01)
            _drain(poses, POSE_TOPIC, got)
        out, err = proc.communicate(timeout=60)  # it ends by its idle timeout
    finally:
        if proc.poll() is None:
            proc.kill()
        poses.close(0)
        frames.close(0)
    assert proc.returncode == 0, err[-2000:]
    assert "internal error" not in err and "Traceback" not in err, err[-2000:]
    assert "dropped" in err  # the hostile ones were seen and counted
    streamed = re.search(r"(\d+) frames", out + err)
    assert streamed and int(streamed.group(1)) >= 10, (out + err)[-2000:]  # it streamed on
    for doc in got:
        check_pose(doc)
        assert _finite(doc)
