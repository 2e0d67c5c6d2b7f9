"""Robot state and references between the control adapter and the vehicle (DESIGN.md section 7).

Wire format: single-frame ZeroMQ messages `TOPIC + JSON`, on PUB/SUB like the pose stream
(`pipevision.io.stream.poses`). Every message carries

    stamp_ns    the time it refers to [ns] (the plant's clock: sensor or control time)
    seq         the publisher's counter, from 0
    frame_id    the frame of its poses/velocities ("world" state, "vehicle" references)
    session     a random id drawn when the publisher starts (a restart starts a new session)
    publish_ns  wall-clock time of publishing [ns] (time.time_ns), for latency

`b"state "` robot state (sensor_msgs/JointState + nav_msgs/Odometry in ROS):
    q_arm (7,) [rad], q_gripper [rad] (motor, finger-angle units), gripper_current_A,
    T_world_vehicle (4, 4) rows (navigation), nu_vehicle (6,) [u v w p q r] body velocity
    feedback [m/s, rad/s], nav_valid, arm_valid, floor_contact (wrist force sensor).
`b"refs "` references (sensor_msgs/JointState velocity + geometry_msgs/TwistStamped):
    qdot_arm_ref (7,) [rad/s], nu_vehicle_ref (6,) [m/s, rad/s] body frame, gripper_cmd
    (-1 open, 0 hold, +1 close), hold (the sender is holding: references are zero),
    pose_stamp_ns and pose_publish_ns of the newest pose used (the latency chain).

Receiving rules (`SequenceGate`, `MessageSubscriber`): a message that breaks the contract (not
JSON, a field missing, of the wrong type or shape, NaN, beyond its physical bound:
`pipevision.io.stream.contract`) is dropped and counted, with a line on stderr at most every
5 s; a message whose seq is not newer than the last accepted one of the same session is
dropped (duplicates, reordering); a message of another session starts that session only when
the current one is stale (the publisher restarted), never while it is live (so a sender cannot
replay old messages under fresh session ids), and the switch is logged; a stream whose last
accepted message was received more than `max_age_s` ago is stale.
"""

from __future__ import annotations

import json
import secrets
import sys
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, TextIO

import numpy as np
import zmq

from pipevision.io.stream import contract as c
from pipevision.io.stream.contract import Drops, MessageError
from pipevision.io.stream.endpoints import bind_publisher
from pipevision.json_types import plain_json

STATE_TOPIC = b"state "
REFS_TOPIC = b"refs "


def new_session() -> str:
    """A random session id (8 hex digits), drawn once per publisher start."""
    return secrets.token_hex(4)


_VEHICLE_SPEEDS = np.array([c.MAX_LINEAR_SPEED] * 3 + [c.MAX_ANGULAR_SPEED] * 3)


@dataclass(frozen=True)
class RobotState:
    """What the vehicle and arm report (ROS: sensor_msgs/JointState + nav_msgs/Odometry)."""

    stamp_ns: int  # measurement time [ns], plant clock
    q_arm: np.ndarray  # (7,) joint encoders [rad]
    T_world_vehicle: np.ndarray  # (4, 4) navigation pose of the vehicle in world (NED)
    nu_vehicle: np.ndarray  # (6,) body velocity feedback [u v w p q r] [m/s, rad/s]
    q_gripper: float = 0.0  # gripper motor angle, finger-angle units [rad]
    gripper_current_A: float = 0.0  # gripper motor current [A]
    nav_valid: bool = True  # the navigation pose is usable
    arm_valid: bool = True  # the joint encoders are usable
    floor_contact: bool = False  # the wrist force sensor feels the floor
    frame_id: str = "world"

    def to_json(self) -> dict[str, Any]:
        """The message body (without seq/session, which the publisher adds)."""
        return {
            "stamp_ns": int(self.stamp_ns),
            "frame_id": self.frame_id,
            "q_arm": np.asarray(self.q_arm, float).tolist(),
            "q_gripper": float(self.q_gripper),
            "gripper_current_A": float(self.gripper_current_A),
            "T_world_vehicle": np.asarray(self.T_world_vehicle, float).tolist(),
            "nu_vehicle": np.asarray(self.nu_vehicle, float).tolist(),
            "nav_valid": bool(self.nav_valid),
            "arm_valid": bool(self.arm_valid),
            "floor_contact": bool(self.floor_contact),
        }

    @classmethod
    def from_json(cls, doc: Mapping[str, Any]) -> RobotState:
        """Parse a state message body; MessageError names a missing or misshapen field."""
        t = "state"
        return cls(
            stamp_ns=c.integer(doc, "stamp_ns", 0, t),
            q_arm=c.vec(doc, "q_arm", (7,), t, c.MAX_JOINT_RAD),
            T_world_vehicle=c.rigid(doc, "T_world_vehicle", t),
            nu_vehicle=c.vec(doc, "nu_vehicle", (6,), t, _VEHICLE_SPEEDS),
            q_gripper=c.number(doc, "q_gripper", 0.0, t, c.MAX_JOINT_RAD),
            gripper_current_A=c.number(doc, "gripper_current_A", 0.0, t, c.MAX_CURRENT_A),
            nav_valid=c.flag(doc, "nav_valid", True, t),
            arm_valid=c.flag(doc, "arm_valid", True, t),
            floor_contact=c.flag(doc, "floor_contact", False, t),
            frame_id=c.text(doc, "frame_id", "world", t),
        )


@dataclass(frozen=True)
class References:
    """What the controller asks of the vehicle and arm (ROS: TwistStamped + JointState)."""

    stamp_ns: int  # control time the references were computed for [ns], plant clock
    qdot_arm_ref: np.ndarray = field(default_factory=lambda: np.zeros(7))  # (7,) [rad/s]
    nu_vehicle_ref: np.ndarray = field(default_factory=lambda: np.zeros(6))  # (6,) body [m/s]
    gripper_cmd: int = 0  # -1 open, 0 hold, +1 close
    hold: bool = False  # the controller is holding (references zero)
    frame_id: str = "vehicle"
    pose_stamp_ns: int = 0  # stamp of the newest pose used (0: none), for latency
    pose_publish_ns: int = 0  # that pose's publish_ns (time.time_ns), for latency

    def to_json(self) -> dict[str, Any]:
        """The message body (without seq/session, which the publisher adds)."""
        return {
            "stamp_ns": int(self.stamp_ns),
            "frame_id": self.frame_id,
            "qdot_arm_ref": np.asarray(self.qdot_arm_ref, float).tolist(),
            "nu_vehicle_ref": np.asarray(self.nu_vehicle_ref, float).tolist(),
            "gripper_cmd": int(self.gripper_cmd),
            "hold": bool(self.hold),
            "pose_stamp_ns": int(self.pose_stamp_ns),
            "pose_publish_ns": int(self.pose_publish_ns),
        }

    @classmethod
    def from_json(cls, doc: Mapping[str, Any]) -> References:
        """Parse a references message body; MessageError names a missing or misshapen field."""
        t = "refs"
        return cls(
            stamp_ns=c.integer(doc, "stamp_ns", 0, t),
            qdot_arm_ref=c.vec(doc, "qdot_arm_ref", (7,), t, c.MAX_JOINT_SPEED),
            nu_vehicle_ref=c.vec(doc, "nu_vehicle_ref", (6,), t, _VEHICLE_SPEEDS),
            gripper_cmd=c.integer(doc, "gripper_cmd", 0, t, -1, 1),
            hold=c.flag(doc, "hold", False, t),
            frame_id=c.text(doc, "frame_id", "vehicle", t),
            pose_stamp_ns=c.integer(doc, "pose_stamp_ns", 0, t),
            pose_publish_ns=c.integer(doc, "pose_publish_ns", 0, t),
        )


MAX_SEQ_JUMP = 1_000_000  # a seq further ahead of the last accepted one is invalid
RESYNC_AFTER = 5  # in-order "old" messages of a stale session that restart its seq


class SequenceGate:
    """Accepts messages in order per session; the freshness of the last accepted one.

    A message is new if its seq is newer than the last accepted one of the current session, or
    it is the first of another session once the current one is stale (a restarted publisher).
    Two rules keep one hostile or corrupt message from silencing a live publisher:

    - a seq more than `MAX_SEQ_JUMP` (10^6) ahead of the last accepted one is invalid: refused
      (`n_invalid`) without advancing the gate;
    - once the session is stale (nothing accepted for `max_age_s`), `RESYNC_AFTER` (5)
      consecutive messages of it in increasing seq that are all "old" restart its seq: the
      last of them is accepted (`n_resyncs`), e.g. after a seq that jumped ahead by less than
      the bound, while the publisher went on counting from where it was.

    Replayed or reordered old messages are still refused while the stream is live (an accepted
    message ends an old run), and a few of them never resync.

    Args:
        max_age_s: the stream is stale when nothing was accepted for this long [s].
    """

    def __init__(self, max_age_s: float = 0.2) -> None:
        self.max_age_s = max_age_s
        self.session: str | None = None
        self.last_seq = -1
        self.last_ns: int | None = None  # time.monotonic_ns() of the last accepted message
        self.n_accepted = self.n_dropped = self.n_sessions = self.n_refused_sessions = 0
        self.n_invalid = self.n_resyncs = 0
        self._old_run = 0  # consecutive in-order old messages of the current session
        self._old_seq = -1  # the newest of them

    def accept(self, session: str, seq: int, now_ns: int | None = None) -> bool:
        """True (and remembered) if the message is new (see the class)."""
        now = time.monotonic_ns() if now_ns is None else now_ns
        if session == self.session and seq > self.last_seq + MAX_SEQ_JUMP:
            self.n_dropped += 1
            self.n_invalid += 1
            return False
        if session == self.session and seq <= self.last_seq and not self._resync(seq, now):
            self.n_dropped += 1
            return False
        if session != self.session:
            if self.session is not None and not self.stale(now):
                self.n_dropped += 1
                self.n_refused_sessions += 1
                return False
            if self.session is not None:
                print(f"session {self.session} -> {session}: the publisher restarted (the old "
                      f"session was silent {self.age_s(now):.2f} s)", file=sys.stderr)  # fmt: skip
            self.session = session
            self.n_sessions += 1
        self.last_seq = seq
        self.last_ns = now
        self.n_accepted += 1
        self._old_run, self._old_seq = 0, -1
        return True

    def _resync(self, seq: int, now: int) -> bool:
        """Count an old seq of the current session; True when it restarts the session's seq."""
        self._old_run = self._old_run + 1 if seq > self._old_seq else 1
        self._old_seq = seq
        if self._old_run < RESYNC_AFTER or not self.stale(now):
            return False
        print(f"session {self.session}: seq {self.last_seq} -> {seq}: {RESYNC_AFTER} messages in "
              "order below the last accepted seq while the stream was stale: resynced (was "
              "that seq corrupt or hostile?)", file=sys.stderr)  # fmt: skip
        self.n_resyncs += 1
        return True

    def age_s(self, now_ns: int | None = None) -> float:
        """Time since the last accepted message [s] (inf before the first)."""
        if self.last_ns is None:
            return float("inf")
        now = time.monotonic_ns() if now_ns is None else now_ns
        return (now - self.last_ns) * 1e-9

    def stale(self, now_ns: int | None = None) -> bool:
        """Nothing accepted within max_age_s."""
        return self.age_s(now_ns) > self.max_age_s


class MessagePublisher:
    """Binds a PUB socket and publishes `topic + JSON` with seq, session and publish_ns.

    Args:
        endpoint: where to bind (`tcp://127.0.0.1:*` picks a free port; see `endpoint`).
        topic: STATE_TOPIC or REFS_TOPIC (or any `b"name "`).
        session: the session id (default: a new random one).
        context: a zmq.Context (default: the process-wide instance).
    """

    def __init__(
        self,
        endpoint: str,
        topic: bytes,
        session: str | None = None,
        context: zmq.Context | None = None,
    ) -> None:
        ctx = context or zmq.Context.instance()
        what = topic.decode().strip()
        self._sock = bind_publisher(ctx, endpoint, what, linger_ms=200, retry_s=2.0)
        self.endpoint = self._sock.getsockopt_string(zmq.LAST_ENDPOINT)
        self.topic = topic
        self.session = session or new_session()
        self._seqs: dict[bytes, int] = {}  # next seq per topic

    @property
    def seq(self) -> int:
        """The next seq of the main topic."""
        return self._seqs.get(self.topic, 0)

    def publish(
        self,
        body: Mapping[str, Any],
        seq: int | None = None,
        payload: bytes = b"",
        topic: bytes | None = None,
    ) -> dict[str, Any]:
        """Publish one message (seq: the topic's next, unless given, e.g. to replay one).

        A binary `payload` (e.g. image bytes) follows the JSON after a newline; `topic` (default
        the publisher's) lets one socket carry several streams, each with its own seq.
        """
        topic = self.topic if topic is None else topic
        doc = dict(body)
        nxt = self._seqs.get(topic, 0)
        doc["seq"] = nxt if seq is None else int(seq)
        doc["session"] = self.session
        doc["publish_ns"] = time.time_ns()
        data = topic + json.dumps(doc, separators=(",", ":")).encode()
        self._sock.send(data + b"\n" + payload if payload else data)
        if seq is None:
            self._seqs[topic] = nxt + 1
        return doc

    def close(self) -> None:
        """Close the socket."""
        self._sock.close()


class MessageSubscriber:
    """Connects a SUB socket to a `MessagePublisher` and applies the `SequenceGate` rules.

    Args:
        endpoint: the publisher's endpoint.
        topic: the topic to receive.
        max_age_s: staleness threshold of the stream [s].
        context: a zmq.Context (needed for inproc://).
        check: parses a message body, raising MessageError when it breaks the contract (e.g.
            `RobotState.from_json`); such a message is dropped (`drops`), never returned.
    """

    def __init__(
        self,
        endpoint: str,
        topic: bytes,
        max_age_s: float = 0.2,
        context: zmq.Context | None = None,
        check: Callable[[Mapping[str, Any]], object] | None = None,
    ) -> None:
        self._sock = (context or zmq.Context.instance()).socket(zmq.SUB)
        self._sock.setsockopt(zmq.LINGER, 0)
        self._sock.setsockopt(zmq.SUBSCRIBE, topic)
        self._sock.connect(endpoint)
        self.topic, self.endpoint = topic, endpoint
        self.gate = SequenceGate(max_age_s)
        self.check = check
        self.drops = Drops(f"{topic.decode().strip()} from {endpoint}")
        self.last: dict[str, Any] | None = None  # the newest accepted message
        self.last_received_ns = 0  # time.time_ns() when it arrived

    def poll(self, timeout_s: float = 0.0) -> list[dict[str, Any]]:
        """Accepted messages within `timeout_s` (it waits for the first only), oldest first."""
        out: list[dict[str, Any]] = []
        ms = max(0, int(timeout_s * 1000))
        while self._sock.poll(ms):
            ms = 0
            data = self._sock.recv()
            try:
                head, _, payload = data[len(self.topic) :].partition(b"\n")
                doc = json.loads(head)
                if not isinstance(doc, dict):
                    raise MessageError("not a JSON object")
                session = c.text(doc, "session", "", "")
                if not session:  # the gate orders by (session, seq): none, no order
                    raise MessageError("no session (the publisher's run id): not a pipevision link")
                seq = c.integer(doc, "seq", -1, "", 0)
                doc.pop("_payload", None)  # only the binary part is the payload, never JSON's
                if payload:
                    doc["_payload"] = payload
                if self.check is not None:
                    self.check(doc)
            except (ValueError, MessageError, RecursionError) as err:
                self.drops.drop(str(err) or type(err).__name__)
                continue
            if self.gate.accept(session, seq):
                out.append(doc)
                self.last, self.last_received_ns = doc, time.time_ns()
        return out

    def stale(self) -> bool:
        """The stream gave nothing new for longer than max_age_s."""
        return self.gate.stale()

    def close(self) -> None:
        """Close the socket."""
        self._sock.close(0)


def run_reporting(
    out: TextIO, hello: dict[str, Any], run: Callable[[], dict[str, Any]], close: Callable[[], None]
) -> dict[str, Any]:
    """Run a process part and report on `out` as JSON lines (the parent process reads them).

    First `hello` (e.g. the endpoint it bound), then {"summary": run()}; `close` runs whatever
    happens.
    """
    try:
        out.write(json.dumps(hello) + "\n")
        out.flush()
        summary = run()
    finally:
        close()
    out.write(json.dumps({"summary": plain_json(summary)}, allow_nan=False) + "\n")  # NaN: null
    out.flush()
    return summary
