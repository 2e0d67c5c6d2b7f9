"""Hostile messages: every receiver's parser and subscriber, fed thousands of generated messages.

A parser either returns values that are finite and within the contract's bounds or raises
`MessageError`, nothing else; a subscriber on loopback never raises, returns only messages that
pass its check, and counts the rest. Mutations of valid messages (one field replaced by
anything JSON can hold, NaN and 1e300 included) reach deeper than random documents.
"""

from __future__ import annotations

import json
import math
import time

import numpy as np
import pytest
import zmq
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pipevision.io.stream import contract
from pipevision.io.stream.contract import MessageError, check_pose
from pipevision.io.stream.frames import check_frame
from pipevision.io.stream.messages import (
    REFS_TOPIC,
    STATE_TOPIC,
    MessageSubscriber,
    References,
    RobotState,
)
from pipevision.io.stream.poses import POSE_TOPIC, PoseSubscriber, pose_message

SCALARS = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(min_value=-(2**70), max_value=2**70),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([1e300, -1e300, 0.0, -0.0, 1e-300]),
    st.text(max_size=8),
)
JSON = st.recursive(
    SCALARS,
    lambda inner: st.one_of(
        st.lists(inner, max_size=8), st.dictionaries(st.text(max_size=6), inner, max_size=5)
    ),
    max_leaves=20,
)


def _state_doc() -> dict:
    T = np.eye(4)
    T[:3, 3] = (1.0, 2.0, 3.5)
    return RobotState(10, np.full(7, 0.1), T, np.zeros(6)).to_json()


def _refs_doc() -> dict:
    return References(10, np.full(7, 0.05), np.full(6, 0.1), 1).to_json()


def _pose_doc() -> dict:
    T = np.eye(4)
    T[:3, 3] = (0.1, 0.2, 1.5)
    res = {"T_cam_pipe": T, "covariance": np.eye(6) * 1e-4, "detected": True,
           "axis_point": [0, 0, 1.5], "axis_dir": [1.0, 0, 0], "radius": 0.05}  # fmt: skip
    return pose_message(res, 10, 3)


def _frame_doc() -> dict:
    return {"shape": [4, 5, 3], "stamp_ns": 7, "seq": 0, "q_arm": [0.0] * 7,
            "gravity_cam": [0, 0.6, 0.8], "_payload": bytes(120)}  # fmt: skip


POSE_FIELDS = ("stamp_ns", "seq", "valid", "T_cam_pipe", "covariance", "cov_axis", "axis_point",
               "axis_dir", "end_point", "radius", "age_s")  # fmt: skip
VALID = {
    "state": (_state_doc, RobotState.from_json),
    "refs": (_refs_doc, References.from_json),
    "pose": (_pose_doc, check_pose),
    "frame": (_frame_doc, check_frame),
}


def _finite_everywhere(value: object) -> bool:
    if isinstance(value, float):
        return math.isfinite(value)
    if isinstance(value, np.ndarray):
        return value.dtype.kind not in "fc" or bool(np.all(np.isfinite(value)))
    if isinstance(value, dict):
        return all(_finite_everywhere(v) for v in value.values())
    if isinstance(value, list | tuple):
        return all(_finite_everywhere(v) for v in value)
    if hasattr(value, "__dataclass_fields__"):
        return all(_finite_everywhere(getattr(value, f)) for f in value.__dataclass_fields__)
    return True


def _within_bounds(kind: str, parsed: object) -> bool:
    if isinstance(parsed, RobotState):
        return bool(np.all(np.abs(parsed.q_arm) <= contract.MAX_JOINT_RAD))
    if isinstance(parsed, References):
        return (
            bool(np.all(np.abs(parsed.qdot_arm_ref) <= contract.MAX_JOINT_SPEED))
            and bool(np.all(np.abs(parsed.nu_vehicle_ref) <= contract.MAX_ANGULAR_SPEED))
            and parsed.gripper_cmd in (-1, 0, 1)
        )
    if kind == "pose" and isinstance(parsed, dict) and parsed.get("valid"):
        return contract.is_rigid(parsed["T_cam_pipe"])
    return True


def _parse_or_refuse(kind: str, doc: object) -> None:
    _, parse = VALID[kind]
    try:
        parsed = parse(doc)  # type: ignore[arg-type]
    except MessageError:
        return
    except AttributeError:
        if not isinstance(doc, dict):  # a parser is given dicts (the subscriber checks that)
            return
        raise
    if kind == "pose":  # the body is passed on as it is: its contract fields are what is used
        parsed = {k: parsed[k] for k in POSE_FIELDS if k in parsed}  # type: ignore[index]
    assert _finite_everywhere(parsed), (kind, doc)
    assert _within_bounds(kind, parsed), (kind, doc)


@pytest.mark.parametrize("kind", sorted(VALID))
def test_the_valid_message_parses(kind):
    make, parse = VALID[kind]
    parse(make())


@pytest.mark.parametrize("kind", sorted(VALID))
@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_one_field_replaced_by_anything(kind, data):
    doc = VALID[kind][0]()
    key = data.draw(st.sampled_from(sorted(doc)))
    doc[key] = data.draw(JSON)
    if data.draw(st.booleans()):
        doc[data.draw(st.text(max_size=6))] = data.draw(JSON)
    _parse_or_refuse(kind, doc)


@pytest.mark.parametrize("kind", sorted(VALID))
@settings(max_examples=200, deadline=None)
@given(doc=st.dictionaries(st.text(max_size=12), JSON, max_size=8))
def test_random_documents(kind, doc):
    _parse_or_refuse(kind, doc)


def test_nan_entries_of_a_pose_are_never_published_valid():
    T = np.eye(4)
    T[0, 3] = np.nan
    assert pose_message({"T_cam_pipe": T}, 1, 0)["valid"] is False
    R = np.eye(4)
    R[:3, :3] *= 2.0  # not a rotation
    assert pose_message({"T_cam_pipe": R}, 1, 0)["valid"] is False
    assert pose_message({"T_cam_pipe": np.eye(4)}, 1, 0)["valid"] is True


def _garbage(rng: np.random.Generator, valid: dict) -> bytes:
    """One hostile message body: bytes, broken JSON, or the valid one with a field spoiled."""
    kind = rng.integers(5)
    if kind == 0:
        return rng.bytes(int(rng.integers(0, 64)))
    if kind == 1:
        return b'{"seq": 1, "session": "s", "stamp_ns": '
    doc = dict(valid)
    key = str(rng.choice(sorted(doc)))
    doc[key] = [float("nan"), "x", 1e300, None, [1, 2], {"a": 1}, -5, True][int(rng.integers(8))]
    return json.dumps(doc).encode()


@pytest.mark.parametrize(
    ("topic", "make", "check"),
    [
        (STATE_TOPIC, _state_doc, RobotState.from_json),
        (REFS_TOPIC, _refs_doc, References.from_json),
    ],
)
def test_a_subscriber_survives_thousands_of_hostile_messages(topic, make, check):
    ctx = zmq.Context.instance()
    pub = ctx.socket(zmq.PUB)
    port = pub.bind_to_random_port("tcp://127.0.0.1")
    sub = MessageSubscriber(f"tcp://127.0.0.1:{port}", topic, max_age_s=10.0, check=check)
    rng = np.random.default_rng(0)
    try:
        good = {**make(), "session": "s"}
        for k in range(200):  # the slow joiner: until the first valid message is through
            pub.send(topic + json.dumps({**good, "seq": k}).encode())
            if sub.poll(0.01):
                break
        else:
            pytest.fail("the subscription never went through")
        got, seq = [], 1000
        for i in range(3000):
            if i % 100 == 0:
                seq += 1
                pub.send(topic + json.dumps({**good, "seq": seq}).encode())
            else:
                pub.send(topic + _garbage(rng, {**good, "seq": seq + 1}))
            if i % 50 == 0:
                got += sub.poll(0.0)
        deadline = time.monotonic() + 5.0
        while time.monotonic() < deadline and sub.poll(0.05):
            pass
        got += sub.poll(0.2)
        for doc in got:
            check(doc)  # everything returned passes the contract
        assert sub.drops.total > 1000
    finally:
        sub.close()
        pub.close(0)


def test_the_pose_subscriber_drops_hostile_poses():
    ctx = zmq.Context.instance()
    pub = ctx.socket(zmq.PUB)
    port = pub.bind_to_random_port("tcp://127.0.0.1")
    sub = PoseSubscriber(f"tcp://127.0.0.1:{port}")
    rng = np.random.default_rng(1)
    good = _pose_doc()
    try:
        for k in range(200):
            pub.send(POSE_TOPIC + json.dumps({**good, "seq": k}).encode())
            if sub.recv(0.01) is not None:
                break
        else:
            pytest.fail("the subscription never went through")
        for _ in range(2000):
            pub.send(POSE_TOPIC + _garbage(rng, good))
        msgs = []
        while (m := sub.recv(0.2)) is not None:
            msgs.append(m)
        for m in msgs:
            check_pose(m.data)
            assert not m.valid or contract.is_rigid(m.T_cam_pipe)
        assert sub.drops.total > 500
    finally:
        sub.close()
        pub.close(0)


@pytest.mark.parametrize("session", [None, "", 7, ["s"]], ids=["missing", "empty", "int", "list"])
def test_a_message_without_a_session_is_dropped(session):
    """The gate orders messages by (session, seq): one without a session has no order."""
    ctx = zmq.Context.instance()
    pub = ctx.socket(zmq.PUB)
    port = pub.bind_to_random_port("tcp://127.0.0.1")
    sub = MessageSubscriber(f"tcp://127.0.0.1:{port}", STATE_TOPIC, check=RobotState.from_json)
    try:
        good = {**_state_doc(), "session": "s"}
        for k in range(200):  # the slow joiner
            pub.send(STATE_TOPIC + json.dumps({**good, "seq": k}).encode())
            if sub.poll(0.01):
                break
        bad = {**good, "seq": 500}
        if session is None:
            del bad["session"]
        else:
            bad["session"] = session
        pub.send(STATE_TOPIC + json.dumps(bad).encode())
        got = sub.poll(0.5)
        assert got == [] and sub.drops.total == 1 and sub.gate.n_accepted >= 1
    finally:
        sub.close()
        pub.close(0)
