"""The message contract's checks: every field typed, finite and within physical bounds.

A receiver parses each message with these (`RobotState.from_json`, `References.from_json`,
the pose stream's parser) and drops one that fails: it counts it, says so on stderr at most
once per `Drops.period_s`, and keeps running. Nothing non-finite or out of bounds gets past
them, whoever sent it. The bounds are physical, far outside what a working controller or plant
sends (docs/io.md, "The message contract").
"""

from __future__ import annotations

import sys
import time
from collections import Counter
from collections.abc import Mapping
from typing import Any, TextIO

import numpy as np

from pipevision.errors import PipevisionError

MAX_STAMP_NS = 2**63 - 1
MAX_JOINT_RAD = 2 * np.pi  # |q| of a joint encoder
MAX_JOINT_SPEED = 5.0  # |qdot| of an arm joint [rad/s] (the MARIS arm: below 1)
MAX_LINEAR_SPEED = 3.0  # |u|, |v|, |w| of the vehicle [m/s]
MAX_ANGULAR_SPEED = 3.0  # |p|, |q|, |r| of the vehicle [rad/s]
MAX_POSITION_M = 1e5  # |translation| of a pose [m]
MAX_CURRENT_A = 100.0  # |gripper motor current| [A]
RIGID_TOL = 1e-3  # |R^T R - I| and the last row of a transform


class MessageError(PipevisionError):
    """A message that does not follow the contract (missing field, wrong type, shape, bound)."""


def vec(
    doc: Mapping[str, Any],
    key: str,
    shape: tuple[int, ...],
    topic: str,
    bound: float | np.ndarray | None = None,
) -> np.ndarray:
    """Field `key` as a finite float array of `shape`, each |entry| <= `bound` when given."""
    try:
        v = np.asarray(doc[key], dtype=float)
    except (KeyError, TypeError, ValueError, OverflowError) as err:
        raise MessageError(f"{topic} message: field {key!r} missing or not numeric") from err
    if v.shape != shape:
        raise MessageError(
            f"{topic} message: {key} must have shape {shape}, got {v.shape}; "
            "check the publisher's version of the contract (docs/io.md)"
        )
    if not np.all(np.isfinite(v)):
        raise MessageError(f"{topic} message: {key} holds NaN or inf")
    if bound is not None and np.any(np.abs(v) > bound):
        raise MessageError(f"{topic} message: {key} beyond its physical bound {bound}")
    return v


def number(
    doc: Mapping[str, Any], key: str, default: float, topic: str, bound: float = np.inf
) -> float:
    """Field `key` (or `default` when absent) as a finite float with |value| <= `bound`."""
    raw = doc.get(key, default)
    if isinstance(raw, bool) or not isinstance(raw, int | float):
        raise MessageError(f"{topic} message: {key} must be a number, got {type(raw).__name__}")
    x = float(raw)
    if not np.isfinite(x) or abs(x) > bound:
        raise MessageError(f"{topic} message: {key} = {raw!r} is not a finite number <= {bound}")
    return x


def integer(
    doc: Mapping[str, Any], key: str, default: int, topic: str, lo: int = 0, hi: int = MAX_STAMP_NS
) -> int:
    """Field `key` (or `default`) as an int in [lo, hi] (a float that is whole is taken)."""
    raw = doc.get(key, default)
    whole = isinstance(raw, float) and np.isfinite(raw) and raw == int(raw)
    if isinstance(raw, bool) or not (isinstance(raw, int) or whole):
        raise MessageError(f"{topic} message: {key} must be a whole number, got {raw!r}")
    n = int(raw)
    if not lo <= n <= hi:
        raise MessageError(f"{topic} message: {key} = {n} outside [{lo}, {hi}]")
    return n


def flag(doc: Mapping[str, Any], key: str, default: bool, topic: str) -> bool:
    """Field `key` (or `default`) as a bool; JSON true/false only."""
    raw = doc.get(key, default)
    if not isinstance(raw, bool):
        raise MessageError(f"{topic} message: {key} must be true or false, got {raw!r}")
    return raw


def text(doc: Mapping[str, Any], key: str, default: str, topic: str) -> str:
    """Field `key` (or `default`) as a short string."""
    raw = doc.get(key, default)
    if not isinstance(raw, str) or len(raw) > 256:
        raise MessageError(f"{topic} message: {key} must be a string (<= 256 chars)")
    return raw


def rigid(doc: Mapping[str, Any], key: str, topic: str) -> np.ndarray:
    """Field `key` as a finite (4, 4) rigid transform: R orthonormal, last row 0 0 0 1."""
    T = vec(doc, key, (4, 4), topic)
    R = T[:3, :3]
    if (
        np.abs(R.T @ R - np.eye(3)).max() > RIGID_TOL
        or np.linalg.det(R) < 0
        or np.abs(T[3] - [0, 0, 0, 1]).max() > RIGID_TOL
        or np.abs(T[:3, 3]).max() > MAX_POSITION_M
    ):
        raise MessageError(f"{topic} message: {key} is not a rigid transform")
    return T


def is_rigid(T: object) -> bool:
    """T is a finite (4, 4) rigid transform."""
    try:
        rigid({"T": T}, "T", "pose")
    except MessageError:
        return False
    return True


def check_pose(doc: object) -> dict[str, Any]:
    """A pose message body checked against the contract (MessageError when it breaks it).

    `valid` needs a finite rigid `T_cam_pipe`; the covariance, axis and end are finite where
    given, the axis direction of unit length, the radius positive.
    """
    t = "pose"
    if not isinstance(doc, dict):
        raise MessageError("pose message: not a JSON object")
    integer(doc, "stamp_ns", 0, t)
    integer(doc, "seq", 0, t)
    text(doc, "frame_id", "cam", t)
    if flag(doc, "valid", False, t) or doc.get("T_cam_pipe") is not None:
        rigid(doc, "T_cam_pipe", t)
    flag(doc, "detected", False, t)
    flag(doc, "stale", False, t)
    if number(doc, "age_s", 0.0, t, 1e9) < 0:
        raise MessageError("pose message: age_s < 0")
    for key in ("covariance", "cov_axis"):
        if doc.get(key) is not None:
            vec(doc, key, (6, 6), t)
    if doc.get("cov_observable") is not None:
        k = len(doc["cov_observable"]) if isinstance(doc["cov_observable"], list) else 0
        vec(doc, "cov_observable", (5, 5) if k == 5 else (4, 4), t)
        vec(doc, "observable_basis", (2, 3), t, 2.0)
    for key in ("axis_point", "end_point"):
        if doc.get(key) is not None:
            vec(doc, key, (3,), t, MAX_POSITION_M)
    if doc.get("axis_point") is not None and doc.get("axis_dir") is None:
        raise MessageError("pose message: axis_point without axis_dir")
    if doc.get("axis_dir") is not None:
        d = vec(doc, "axis_dir", (3,), t, 2.0)
        if abs(float(np.linalg.norm(d)) - 1.0) > 1e-3:
            raise MessageError("pose message: axis_dir is not a unit vector")
    if doc.get("radius") is not None and not 0 < number(doc, "radius", 0.0, t, 100.0):
        raise MessageError("pose message: radius must be > 0")
    return doc


class Drops:
    """Counts the messages a receiver dropped, and says so at most once per `period_s`.

    Args:
        what: the stream, for the log line ("state from tcp://...").
        period_s: the shortest time between two log lines [s].
        out: where the lines go (stderr).
    """

    def __init__(self, what: str, period_s: float = 5.0, out: TextIO | None = None) -> None:
        self.what, self.period_s, self.out = what, period_s, out
        self.counts: Counter[str] = Counter()  # reason (first words) -> messages dropped
        self._last_log = -np.inf
        self._since = 0

    @property
    def total(self) -> int:
        """Messages dropped so far."""
        return sum(self.counts.values())

    def drop(self, reason: str) -> None:
        """Count one dropped message; log a line when the last one is `period_s` old."""
        self.counts[reason.split(":")[0][:60]] += 1
        self._since += 1
        now = time.monotonic()
        if now - self._last_log >= self.period_s:
            out = self.out or sys.stderr
            print(f"{self.what}: dropped {self._since} message(s) that break the contract "
                  f"(docs/io.md), the last: {reason}", file=out, flush=True)  # fmt: skip
            self._last_log, self._since = now, 0
