"""The signals a bag's stereo pairs need besides images: joint angles, accelerations, camera_info.

`SignalStream` is fed the JointState, Imu, CameraInfo and Odometry messages of a bag (none of
them is required) in the images' pass (`BagSource.pending`: a pair waits until the signals cover
its stamp) and keeps every sample by stamp. A sample that cannot be used (a NaN, a wrong number
of values) is kept as NaN, so a pair interpolated from it is recognised, and its reason is kept
by stamp for the pair's fault row (`pipevision.io.bags.pair_faults`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from pipevision.io.bags.pair_faults import joint_sample_problem
from pipevision.io.bags.stamps import SampledSignal
from pipevision.io.bags.topics import BagTopics
from pipevision.transforms import R_from_quat_wxyz, make_T


@dataclass
class BagSignals:
    """Joint angles, accelerations and camera_info stamps of one bag."""

    joints: SampledSignal | None = None  # (N, 7) arm joint angles [rad]; NaN rows: bad samples
    acc: SampledSignal | None = None  # (N, 3) linear acceleration, IMU axes [m/s^2]
    bad: dict[str, dict[int, str]] = field(default_factory=dict)  # topic -> {stamp: problem}
    info_stamps: dict[str, np.ndarray] = field(default_factory=dict)  # side -> sorted stamps
    info_half_period_ns: dict[str, int] = field(default_factory=dict)  # side -> median gap / 2
    odom: SampledSignal | None = None  # (N, 7) vehicle position [m] + quaternion (w, x, y, z)


def odom_pose(odom: SampledSignal | None, t: int, gap_ns: int) -> np.ndarray | None:
    """(4, 4) the odometry's pose (child frame in its fixed frame) at `t`, or None.

    Position and quaternion are interpolated linearly (the quaternion renormalised: the
    rotation between two samples is small); None without a sample within `gap_ns`.
    """
    if odom is None:
        return None
    v = odom.interpolate(t, gap_ns)
    if v is None:
        return None
    R = np.reshape(R_from_quat_wxyz(v[3:] / np.linalg.norm(v[3:])), (3, 3))
    return make_T(R, v[:3])


def header_stamp_ns(msg: Any, fallback_ns: int) -> int:
    """A message's header stamp [ns] (the bag stamp when the header's is zero)."""
    stamp = msg.header.stamp
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec) or int(fallback_ns)


def gravity_at(
    acc: SampledSignal | None, R_cam_imu: np.ndarray | None, t: int, half_ns: int, gap_ns: int
) -> np.ndarray | None:
    """Gravity's unit direction in `cam` at `t`: the mean acceleration around it, negated.

    NaN when a sample it averages is NaN (a bad sample); None without IMU data near `t`.
    """
    if acc is None or R_cam_imu is None:
        return None
    a = acc.mean_around(t, half_ns)
    if a is None:
        a = acc.interpolate(t, gap_ns)
    if a is None:
        return None
    n = float(np.linalg.norm(a))
    if not np.isfinite(n):
        return np.full(3, np.nan)
    if not n:
        return None
    # An accelerometer at rest measures the reaction to gravity: gravity points along -a.
    return R_cam_imu @ (-a / n)


class _Growing:
    """Samples kept in stamp order as they come; `signal()` is an immutable view, no copy.

    A sample stamped before the last goes into a new buffer at its place (after equal stamps,
    as a stable sort puts it): views taken before keep the old buffer. Appending in order
    writes past every view's end.
    """

    def __init__(self, width: int) -> None:
        self.stamps = np.empty(64, np.int64)
        self.values = np.empty((64, width)) if width else None
        self.n = 0

    def append(self, stamp: int, value: np.ndarray | None = None) -> None:
        n = self.n
        late = n > 0 and stamp < self.stamps[n - 1]
        i = int(np.searchsorted(self.stamps[:n], stamp, side="right")) if late else n
        if late or n == self.stamps.size:  # new buffers (doubled when full)
            size = 2 * self.stamps.size if n == self.stamps.size else self.stamps.size
            self.stamps = _spread(self.stamps, n, i, size)
            if self.values is not None:
                self.values = _spread(self.values, n, i, size)
        self.stamps[i] = stamp
        if self.values is not None:
            self.values[i] = value
        self.n = n + 1

    def signal(self) -> SampledSignal | None:
        """The samples so far as a SampledSignal (None without samples)."""
        if not self.n:
            return None
        assert self.values is not None
        return SampledSignal.presorted(self.stamps[: self.n], self.values[: self.n])

    def sorted_stamps(self) -> np.ndarray:
        return self.stamps[: self.n]


def _spread(a: np.ndarray, n: int, i: int, size: int) -> np.ndarray:
    """A new buffer of `size` rows holding a[:n] with row i left free (the rest moved down)."""
    out = np.empty((size, *a.shape[1:]), a.dtype)
    out[:i], out[i + 1 : n + 1] = a[:i], a[i:n]
    return out


class SignalStream:
    """A bag's signal topics, fed message by message in the same pass as the images.

    The images' pass (`pipevision.io.bags.source.BagSource.pending`) reads these topics too and
    holds each matched pair until `covers` its stamp: every signal topic has either sent all its
    messages (the bag's index counts) or reached a sample stamped at or after the pair (joints;
    the IMU's window; camera_info's matching distance). The pair's `snapshot()` then gives what
    the stream fed the whole bag gives at that stamp, for topics whose stamps increase in
    bag order (a topic whose samples arrive out of stamp order is sorted, and is exact once it
    is read to the stamp). The camera_info period is the median gap of the stamps so far (the
    first 64 gaps: a dropped message later does not change it).

    Args:
        topics: the bag's topics.
        joint_names: the arm joints, in order.
        with_imu: read the IMU's acceleration.
        counts: messages per topic (the bag's index).
        tolerance_ns: the pairs' stamp tolerance (the right image's stamp may be this late).
        imu_half_ns: half the IMU averaging window.
    """

    def __init__(
        self,
        topics: BagTopics,
        joint_names: tuple[str, ...],
        with_imu: bool,
        counts: dict[str, int],
        tolerance_ns: int,
        imu_half_ns: int,
        with_odom: bool = False,
    ) -> None:
        wanted = {
            topics.joints: "joints",
            topics.imu if with_imu else None: "imu",
            topics.left_info: "left",
            topics.right_info: "right",
            topics.odom if with_odom else None: "odom",
        }
        wanted.pop(None, None)
        self.wanted: dict[str, str] = {t: w for t, w in wanted.items() if t is not None}
        self.joint_names = joint_names
        self.remaining = {t: int(counts.get(t, 0)) for t in self.wanted}
        self.latest = {t: -(2**62) for t in self.wanted}
        self.tolerance_ns, self.imu_half_ns = tolerance_ns, imu_half_ns
        self.bad: dict[str, dict[int, str]] = {}
        self.joints = _Growing(len(joint_names))
        self.acc = _Growing(3)
        self.infos = {"left": _Growing(0), "right": _Growing(0)}
        self.odom = _Growing(7)  # position (3) [m], quaternion (w, x, y, z), one hemisphere
        self._half: dict[str, tuple[int, int]] = {}  # side -> (stamps seen, half period)

    @property
    def topics(self) -> list[str]:
        """The signal topics to read."""
        return list(self.wanted)

    def add(self, topic: str, t_bag: int, msg: Any) -> None:
        """Fold in one message of a signal topic."""
        what, t = self.wanted[topic], header_stamp_ns(msg, t_bag)
        self.remaining[topic] -= 1
        self.latest[topic] = max(self.latest[topic], t)
        if what == "joints":
            names = [str(n) for n in msg.name]
            if names and not set(self.joint_names) <= set(names):
                return  # not the arm's JointState (another part of the robot)
            position = np.asarray(msg.position, float).reshape(-1)
            problem = joint_sample_problem(names, position, self.joint_names)
            if problem:
                self.bad.setdefault(topic, {})[t] = problem
                q = np.full(len(self.joint_names), np.nan)
            elif names:
                index = {n: i for i, n in enumerate(names)}
                q = position[[index[n] for n in self.joint_names]]
            else:
                q = position
            if q.size != len(self.joint_names):  # unusable as the arm's angles
                q = np.full(len(self.joint_names), np.nan)
            self.joints.append(t, q)
        elif what == "imu":
            a = msg.linear_acceleration
            v = np.array([a.x, a.y, a.z], float)
            if not np.all(np.isfinite(v)):
                self.bad.setdefault(topic, {})[t] = f"linear_acceleration is not finite ({v})"
            self.acc.append(t, v)
        elif what == "odom":
            pose = msg.pose.pose
            p, q = pose.position, pose.orientation
            v = np.array([p.x, p.y, p.z, q.w, q.x, q.y, q.z], float)
            n = float(np.linalg.norm(v[3:]))
            if not (np.all(np.isfinite(v)) and n > 0):
                return  # an unusable pose is no sample (the tracking predicts without it)
            v[3:] /= n
            g = self.odom
            if g.n and float(v[3:] @ g.values[g.n - 1, 3:]) < 0:  # type: ignore[index]
                v[3:] = -v[3:]  # the same rotation, next to the last (interpolation)
            g.append(t, v)
        else:
            self.infos[what].append(t)

    def _half_period(self, side: str) -> int:
        g = self.infos[side]
        n, half = self._half.get(side, (-1, 0))
        if n == g.n or n > 64:  # unchanged, or frozen from the first 64 gaps
            return half
        stamps = g.sorted_stamps()
        half = int(np.median(np.diff(stamps)) // 2) if stamps.size > 1 else 0
        self._half[side] = (g.n, half)
        return half

    def covers(self, stamp_ns: int) -> bool:
        """True when every signal topic is read far enough for a pair at `stamp_ns`."""
        t = stamp_ns + self.tolerance_ns
        for topic, what in self.wanted.items():
            if self.remaining[topic] <= 0:
                continue
            ahead = 0
            if what == "imu":
                ahead = self.imu_half_ns
            elif what in ("left", "right"):
                ahead = max(self.tolerance_ns, self._half_period(what))
            if self.latest[topic] < t + ahead:
                return False
        return True

    def snapshot(self) -> BagSignals:
        """The signals read so far (immutable: later messages do not change it)."""
        out = BagSignals(self.joints.signal(), self.acc.signal(), odom=self.odom.signal())
        out.bad = {k: dict(v) for k, v in self.bad.items()}
        for side, g in self.infos.items():
            if g.n:
                out.info_stamps[side] = g.sorted_stamps()
                out.info_half_period_ns[side] = self._half_period(side)
        return out
