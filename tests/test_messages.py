"""Message contract of the control adapter: round trips and the seq/session/stale rules."""

from __future__ import annotations

import time

import numpy as np
import pytest

from pipevision.io.stream.frames import FRAME_TOPIC, frame_from_message, publish_frame
from pipevision.io.stream.messages import (
    MAX_SEQ_JUMP,
    REFS_TOPIC,
    RESYNC_AFTER,
    STATE_TOPIC,
    MessageError,
    MessagePublisher,
    MessageSubscriber,
    References,
    RobotState,
    SequenceGate,
)
from pipevision.vision.frame import StereoFrame


def _state(rng: np.random.Generator) -> RobotState:
    T = np.eye(4)
    T[:3, 3] = rng.normal(size=3)
    return RobotState(123, rng.normal(size=7), T, rng.normal(size=6), 0.3, 1.2, True, False, True)


def test_state_and_refs_round_trip() -> None:
    rng = np.random.default_rng(0)
    for _ in range(10):
        s = _state(rng)
        back = RobotState.from_json(s.to_json())
        np.testing.assert_array_equal(back.q_arm, s.q_arm)
        np.testing.assert_array_equal(back.T_world_vehicle, s.T_world_vehicle)
        assert (back.arm_valid, back.floor_contact, back.q_gripper) == (False, True, 0.3)
        r = References(5, rng.normal(size=7), rng.normal(size=6), -1, True)
        rb = References.from_json(r.to_json())
        np.testing.assert_array_equal(rb.nu_vehicle_ref, r.nu_vehicle_ref)
        assert (rb.gripper_cmd, rb.hold, rb.frame_id) == (-1, True, "vehicle")


def test_misshapen_field_names_it() -> None:
    doc = _state(np.random.default_rng(1)).to_json()
    doc["q_arm"] = [0.0] * 6
    with pytest.raises(MessageError, match=r"q_arm must have shape \(7,\), got \(6,\)"):
        RobotState.from_json(doc)
    with pytest.raises(MessageError, match="nu_vehicle_ref"):
        References.from_json({"qdot_arm_ref": [0.0] * 7})


def test_gate_drops_old_and_duplicate_seq_accepts_new_session() -> None:
    g = SequenceGate(max_age_s=0.2)
    seqs = [0, 1, 1, 3, 2, 4, 0]
    got = [g.accept("a", s, now_ns=0) for s in seqs]
    assert got == [True, True, False, True, False, True, False]
    assert not g.accept("b", 0, now_ns=100_000_000)  # "a" is live: no switch (replays)
    assert g.n_refused_sessions == 1
    t = 300_000_000  # "a" silent for 0.3 s > max_age_s: the publisher restarted
    assert g.accept("b", 0, now_ns=t)  # a new session, seq 0
    assert not g.accept("b", 0, now_ns=t)
    assert not g.accept("a", 5, now_ns=t)  # the old session cannot come back while b is live
    assert g.accept("b", 1, now_ns=t)
    assert (g.n_accepted, g.n_dropped, g.n_sessions) == (6, 6, 2)


def test_alternating_sessions_cannot_replay_old_messages() -> None:
    """A sender that draws a new session id per message while the real one is live gets nothing
    through (this steered the arm into the floor in the closed loop)."""
    g = SequenceGate(max_age_s=0.2)
    real = [g.accept("real", k, now_ns=k * 10_000_000) for k in range(100)]
    fake = [g.accept(f"x{k}", 0, now_ns=k * 10_000_000 + 5_000_000) for k in range(100)]
    assert all(real) and not any(fake) and g.session == "real"


def test_a_hostile_seq_far_ahead_does_not_silence_the_publisher() -> None:
    """#139: one message with seq 2^62 in the live session is refused, the gate not moved."""
    g = SequenceGate(max_age_s=0.2)
    ms = 10_000_000
    assert all(g.accept("s", k, now_ns=k * ms) for k in range(5))
    assert not g.accept("s", 2**62, now_ns=5 * ms)
    assert not g.accept("s", 4 + MAX_SEQ_JUMP + 1, now_ns=5 * ms)
    assert all(g.accept("s", k, now_ns=k * ms) for k in range(5, 25))
    assert (g.n_invalid, g.n_accepted, g.last_seq) == (2, 25, 24)
    assert not any(g.accept("s", k, now_ns=30 * ms) for k in (3, 10, 24))  # replays: refused


def test_a_seq_ahead_within_the_bound_resyncs_once_the_stream_is_stale() -> None:
    g = SequenceGate(max_age_s=0.2)
    ms = 10_000_000
    assert all(g.accept("s", k, now_ns=k * ms) for k in range(5))
    assert g.accept("s", 900_000, now_ns=5 * ms)  # within the bound: accepted
    got = [g.accept("s", k, now_ns=k * ms) for k in range(6, 60)]
    # refused while the gate is fresh (< 0.2 s after seq 900000), then resynced once
    first = got.index(True)
    assert 0.2 < (6 + first - 5) * 0.01 <= 0.22 and all(got[first:]) and g.n_resyncs == 1
    assert g.last_seq == 59


def test_old_messages_replayed_among_live_ones_never_resync() -> None:
    g = SequenceGate(max_age_s=0.2)
    ms = 10_000_000
    for k in range(100, 200):  # live at 100 Hz, and a replay of 0..99 in order between
        assert g.accept("s", k, now_ns=k * ms)
        assert not g.accept("s", k - 100, now_ns=k * ms + 1)
    late = [g.accept("s", k, now_ns=(300 + k) * ms) for k in range(RESYNC_AFTER - 1)]
    assert not any(late) and g.n_resyncs == 0  # stale, but fewer than RESYNC_AFTER


def test_gate_stale_after_max_age() -> None:
    g = SequenceGate(max_age_s=0.2)
    assert g.stale(now_ns=0)  # nothing yet
    g.accept("a", 0, now_ns=1_000_000_000)
    assert not g.stale(now_ns=1_150_000_000)
    assert g.stale(now_ns=1_250_000_000)
    assert g.age_s(now_ns=1_250_000_000) == pytest.approx(0.25)


def _connect(pub: MessagePublisher, sub: MessageSubscriber, topic: bytes) -> None:
    """Publish throw-away messages until the subscription is through (slow joiner)."""
    for _ in range(200):
        pub.publish({"stamp_ns": 0}, seq=-1, topic=topic)
        if sub._sock.poll(10):
            sub._sock.recv()
            while sub._sock.poll(20):
                sub._sock.recv()
            return
    raise AssertionError("subscriber never connected")


def test_transport_drops_replays_and_accepts_restart() -> None:
    pub = MessagePublisher("tcp://127.0.0.1:*", REFS_TOPIC)
    sub = MessageSubscriber(pub.endpoint, REFS_TOPIC, max_age_s=0.5)
    try:
        _connect(pub, sub, REFS_TOPIC)
        body = References(1).to_json()
        for s in (0, 1, 2):
            pub.publish(body, seq=s)
        pub.publish(body, seq=1)  # duplicate
        pub.publish(body, seq=0)  # out of order
        got: list[dict] = []
        deadline = time.monotonic() + 2.0
        while len(got) < 3 and time.monotonic() < deadline:
            got += sub.poll(0.1)
        sub.poll(0.2)
        assert [d["seq"] for d in got] == [0, 1, 2]
        assert sub.gate.n_dropped >= 2
        assert not sub.stale()
        time.sleep(0.6)
        assert sub.stale()
        # the publisher restarts on the same endpoint: seq back at 0, a new session
        endpoint, old = pub.endpoint, pub.session
        pub.close()
        pub = MessagePublisher(endpoint, REFS_TOPIC)
        assert pub.session != old
        _connect(pub, sub, REFS_TOPIC)
        for _ in (0, 1):
            pub.publish(body)
        again: list[dict] = []
        deadline = time.monotonic() + 2.0
        while len(again) < 2 and time.monotonic() < deadline:
            again += sub.poll(0.1)
        assert [(d["session"], d["seq"]) for d in again] == [(pub.session, 0), (pub.session, 1)]
        assert not sub.stale()
    finally:
        sub.close()
        pub.close()


def test_frame_message_round_trip() -> None:
    rng = np.random.default_rng(2)
    left = rng.integers(0, 255, (6, 8, 3), dtype=np.uint8)
    right = rng.integers(0, 255, (6, 8, 3), dtype=np.uint8)
    frame = StereoFrame(left, right, 77, q_arm=np.arange(7.0), gravity_cam=np.array([0, 0, 1.0]))
    pub = MessagePublisher("tcp://127.0.0.1:*", STATE_TOPIC)
    sub = MessageSubscriber(pub.endpoint, FRAME_TOPIC)
    try:
        _connect(pub, sub, FRAME_TOPIC)
        publish_frame(pub, frame, render_ns=5)
        docs = sub.poll(2.0)
        back = frame_from_message(docs[-1])
        np.testing.assert_array_equal(back.left, left)
        np.testing.assert_array_equal(back.right, right)
        np.testing.assert_array_equal(back.q_arm, frame.q_arm)
        assert back.stamp_ns == 77 and docs[-1]["render_ns"] == 5
    finally:
        sub.close()
        pub.close()


def test_state_and_refs_publishers_refuse_a_busy_endpoint_naming_themselves(tmp_path):
    """They bind through the pose publisher's checks: a second publisher on one ipc:// path, a
    busy tcp port (after the retry) and a malformed endpoint are errors, not a silent takeover."""
    from pipevision.errors import ConfigError, OutputError

    path = f"ipc://{tmp_path}/state.sock"
    first = MessagePublisher(path, STATE_TOPIC)
    try:
        with pytest.raises(OutputError, match="state publisher"):
            MessagePublisher(path, STATE_TOPIC)
    finally:
        first.close()
    tcp = MessagePublisher("tcp://127.0.0.1:*", REFS_TOPIC)
    try:
        t0 = time.monotonic()
        with pytest.raises(OutputError, match=r"refs publisher to tcp://127\.0\.0\.1:\d+"):
            MessagePublisher(tcp.endpoint, REFS_TOPIC)
        assert time.monotonic() - t0 >= 1.9  # retried while the port might be closing
    finally:
        tcp.close()
    with pytest.raises(ConfigError):
        MessagePublisher("tcp://127.0.0.1:99999", REFS_TOPIC)
