"""Pose streaming over ZeroMQ PUB/SUB: the publisher binds, controllers connect.

Wire format (DESIGN.md section 2): single-frame messages `b"pose " + JSON` with

    stamp_ns, seq, frame_id   the left image's stamp [ns], the pair's index, the pose's frame
    valid, detected           a pose (T_cam_pipe) is given; the pipe (or its axis) was seen
    T_cam_pipe                (4, 4) rows, position (3,) [m], quat_xyzw (4,), or null
    covariance                (6, 6) rows of (x, y, z, rx, ry, rz) [m, rad], or null
    cov_axis                  (6, 6) of [axis_point; axis_dir] in `cam`, or null (no gravity
                              needed; docs/pose.md)
    cov_observable            (5, 5) [across-axis position (2) [m], direction (2) [rad], end
                              along the axis (1) [m]] in observable_basis, (4, 4) without an
                              end, or null; observable_basis (2, 3) rows b1, b2 in `cam`
    axis_point, axis_dir, end_point, radius   as in `pipevision detect --json`
    publish_ns                wall-clock time of publishing [ns] (time.time_ns)
    session                   random id of the publisher's run (a restart: a new session)
    age_s                     time from receiving the frame to publishing its pose [s]
    stale                     age_s > the publisher's max_age_s

and `b"hb " + {"publish_ns"}` heartbeats every `heartbeat_s`. Messages are single-frame because
ZeroMQ's CONFLATE (latest-only delivery) does not support multi-part messages.

Slow joiner: a SUB socket misses whatever is published before its subscription reaches the
publisher. `PoseSubscriber.wait_ready()` waits for the first heartbeat, which travels behind the
subscription on the same connection: every pose published after it returns is delivered, in
order (up to the high-water marks). With `conflate=True` only the newest message is kept, and
`wait_ready` waits for the first pose instead.
"""

from __future__ import annotations

import json
import secrets
import threading
import time
from collections import deque
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import zmq

from pipevision.io.stream import contract
from pipevision.io.stream.endpoints import bind_publisher
from pipevision.json_types import plain_json
from pipevision.transforms import quat_xyzw

DEFAULT_ENDPOINT = "tcp://127.0.0.1:5556"
POSE_TOPIC = b"pose "
HEARTBEAT_TOPIC = b"hb "


def pose_message(
    result: Mapping[str, Any],
    stamp_ns: int,
    seq: int,
    frame_id: str = "cam",
    age_s: float = 0.0,
    max_age_s: float = 0.5,
) -> dict[str, Any]:
    """The JSON object published for one pair's result (see the module docstring)."""
    T = result.get("T_cam_pipe")
    if T is not None and not contract.is_rigid(T):
        T = None  # a NaN or non-rigid pose is never published as valid
    cov = result.get("covariance")
    msg: dict[str, Any] = {
        "stamp_ns": int(stamp_ns),
        "seq": int(seq),
        "frame_id": frame_id,
        "valid": T is not None,
        "detected": bool(result.get("detected")),
        "T_cam_pipe": None,
        "position": None,
        "quat_xyzw": None,
        "covariance": None if cov is None else np.asarray(cov, float).reshape(6, 6).tolist(),
    }
    if T is not None:
        T = np.asarray(T, float).reshape(4, 4)
        msg["T_cam_pipe"] = T.tolist()
        msg["position"] = T[:3, 3].tolist()
        msg["quat_xyzw"] = quat_xyzw(T[:3, :3]).tolist()
    for key in ("axis_point", "axis_dir", "end_point", "radius"):
        msg[key] = plain_json(result.get(key))
    for key in ("cov_axis", "cov_observable", "observable_basis"):
        msg[key] = plain_json(result.get(key))
    msg["publish_ns"] = time.time_ns()
    msg["age_s"] = float(age_s)
    msg["stale"] = bool(age_s > max_age_s)
    return msg


class PosePublisher:
    """Publishes pose messages on a bound PUB socket, with heartbeats from a background thread.

    Args:
        endpoint: where to bind (`tcp://127.0.0.1:PORT`, `tcp://127.0.0.1:*` for a free port,
            `ipc://PATH`, `inproc://NAME` with a shared `context`).
        heartbeat_s: period of the heartbeats that let subscribers know they are connected [s].
        max_age_s: a pose published later than this after its frame arrived is flagged stale [s].
        context: a zmq.Context (default: the process-wide instance).
    """

    def __init__(
        self,
        endpoint: str = DEFAULT_ENDPOINT,
        heartbeat_s: float = 0.1,
        max_age_s: float = 0.5,
        context: zmq.Context | None = None,
    ) -> None:
        self._ctx = context or zmq.Context.instance()
        self._sock = bind_publisher(self._ctx, endpoint, "pose", linger_ms=500, hwm=10_000)
        self.endpoint = self._sock.getsockopt_string(zmq.LAST_ENDPOINT)
        self.max_age_s = max_age_s
        self.session = secrets.token_hex(4)  # receivers accept seq 0 again after a restart
        self.n_published = 0
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._beat, args=(heartbeat_s,), daemon=True)
        self._thread.start()

    def _send(self, topic: bytes, doc: Mapping[str, Any]) -> None:
        data = topic + json.dumps(doc, separators=(",", ":")).encode()
        with self._lock:
            self._sock.send(data)

    def _beat(self, period_s: float) -> None:
        while not self._stop.wait(period_s):
            self._send(HEARTBEAT_TOPIC, {"publish_ns": time.time_ns()})

    def publish(
        self,
        result: Mapping[str, Any],
        stamp_ns: int,
        seq: int,
        frame_id: str = "cam",
        received_ns: int | None = None,
    ) -> dict[str, Any]:
        """Publish one pair's result; `received_ns` (time.monotonic_ns) sets age_s and stale."""
        age = 0.0 if received_ns is None else (time.monotonic_ns() - received_ns) * 1e-9
        msg = pose_message(result, stamp_ns, seq, frame_id, age, self.max_age_s)
        msg["session"] = self.session
        self._send(POSE_TOPIC, msg)
        self.n_published += 1
        return msg

    def close(self) -> None:
        """Stop the heartbeats and close the socket (pending messages get LINGER to go out)."""
        self._stop.set()
        self._thread.join(timeout=2.0)
        with self._lock:
            self._sock.close()

    def __enter__(self) -> PosePublisher:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


@dataclass(frozen=True)
class PoseMessage:
    """One received pose, as a controller uses it."""

    stamp_ns: int  # the left image's stamp [ns]
    seq: int  # the pair's index at the publisher
    frame_id: str  # frame of T_cam_pipe (the left camera)
    valid: bool  # T_cam_pipe is given
    detected: bool  # the pipe or its axis was seen
    T_cam_pipe: np.ndarray | None  # (4, 4) or None
    covariance: np.ndarray | None  # (6, 6) or None
    received_ns: int  # time.monotonic_ns() at reception
    age_s: float  # the publisher's frame-to-publish time [s]
    stale: bool  # flagged by the publisher, or older than max_age_s when returned
    data: dict[str, Any]  # the whole JSON object

    def age_now_s(self, now_ns: int | None = None) -> float:
        """Time since the frame arrived at the publisher, as far as this side can tell [s]."""
        now = time.monotonic_ns() if now_ns is None else now_ns
        return self.age_s + (now - self.received_ns) * 1e-9


def _parse(data: bytes, received_ns: int) -> PoseMessage:
    try:
        doc = contract.check_pose(json.loads(data[len(POSE_TOPIC) :]))
    except (ValueError, RecursionError) as err:  # not JSON
        raise contract.MessageError(f"pose message: not JSON ({err})") from err
    T, cov = doc.get("T_cam_pipe"), doc.get("covariance")
    valid = bool(doc.get("valid"))
    return PoseMessage(
        stamp_ns=int(doc["stamp_ns"]),
        seq=int(doc["seq"]),
        frame_id=str(doc.get("frame_id", "cam")),
        valid=valid,
        detected=bool(doc.get("detected")),
        T_cam_pipe=np.asarray(T, float) if valid else None,
        covariance=None if cov is None else np.asarray(cov, float),
        received_ns=received_ns,
        age_s=float(doc.get("age_s", 0.0)),
        stale=bool(doc.get("stale", False)),
        data=doc,
    )


class PoseSubscriber:
    """Receives pose messages from a `PosePublisher` (connects; the publisher binds).

    Args:
        endpoint: the publisher's endpoint (its `endpoint` attribute).
        conflate: keep only the newest message (ZeroMQ CONFLATE): a controller that only wants
            the latest pose; `recv` then returns that one and no backlog.
        max_age_s: `latest` flags a pose stale when its age exceeds this [s].
        context: a zmq.Context (needed for inproc://).
    """

    def __init__(
        self,
        endpoint: str = DEFAULT_ENDPOINT,
        conflate: bool = False,
        max_age_s: float = 0.5,
        context: zmq.Context | None = None,
    ) -> None:
        self._ctx = context or zmq.Context.instance()
        self._sock = self._ctx.socket(zmq.SUB)
        self._sock.setsockopt(zmq.LINGER, 0)
        self.conflate = conflate
        if conflate:
            self._sock.setsockopt(zmq.CONFLATE, 1)  # must precede connect
        else:
            self._sock.setsockopt(zmq.RCVHWM, 10_000)
        self._sock.setsockopt(zmq.SUBSCRIBE, POSE_TOPIC)
        if not conflate:
            self._sock.setsockopt(zmq.SUBSCRIBE, HEARTBEAT_TOPIC)
        self._sock.connect(endpoint)
        self.endpoint = endpoint
        self.max_age_s = max_age_s
        self.ready = False
        self._backlog: deque[PoseMessage] = deque()
        self.drops = contract.Drops(f"poses from {endpoint}")
        self._last: PoseMessage | None = None

    def _read(self, timeout_s: float | None) -> bool:
        """Receive one message into the backlog (heartbeats only mark readiness)."""
        ms = None if timeout_s is None else max(0, int(timeout_s * 1000))
        if not self._sock.poll(ms):
            return False
        data = self._sock.recv()
        self.ready = True
        if data.startswith(POSE_TOPIC):
            try:
                self._backlog.append(_parse(data, time.monotonic_ns()))
            except contract.MessageError as err:
                self.drops.drop(str(err))
        return True

    def wait_ready(self, timeout_s: float = 5.0) -> bool:
        """Wait until connected (first heartbeat; first pose when conflating); False on timeout."""
        deadline = time.monotonic() + timeout_s
        while not self.ready:
            left = deadline - time.monotonic()
            if left <= 0 or not self._read(left):
                return self.ready
        return True

    def recv(self, timeout_s: float | None = 1.0) -> PoseMessage | None:
        """The next pose in publishing order; None if none arrives within `timeout_s`."""
        deadline = None if timeout_s is None else time.monotonic() + timeout_s
        while not self._backlog:
            left = None if deadline is None else deadline - time.monotonic()
            if left is not None and left <= 0:
                return None
            self._read(left)
        msg = self._backlog.popleft()
        self._last = msg
        return msg

    def latest(self, timeout_s: float = 0.0) -> PoseMessage | None:
        """The newest pose received so far (draining the backlog), with `stale` up to date.

        Waits up to `timeout_s` for a first pose. The returned message is stale if the publisher
        flagged it or if it is older than `max_age_s` now (no newer pose came in time).
        """
        while self._read(0):
            pass
        if not self._backlog and self._last is None and timeout_s > 0:
            self.recv(timeout_s)
        if self._backlog:
            self._last = self._backlog[-1]
            self._backlog.clear()
        if self._last is None:
            return None
        last = self._last
        stale = last.stale or last.age_now_s() > self.max_age_s
        return last if stale == last.stale else _replace_stale(last, stale)

    def close(self) -> None:
        """Close the socket."""
        self._sock.close(0)

    def __enter__(self) -> PoseSubscriber:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _replace_stale(msg: PoseMessage, stale: bool) -> PoseMessage:
    import dataclasses

    return dataclasses.replace(msg, stale=stale)
