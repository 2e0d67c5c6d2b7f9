"""The signals a bag's stereo pairs need besides images: joint angles, accelerations, camera_info.

`read_signals` makes one pass over the JointState, Imu and CameraInfo topics of a bag (none of
them is required) and keeps every sample by stamp. A sample that cannot be used (a NaN, a wrong
number of values) is kept as NaN, so a pair interpolated from it is recognised, and its reason is
kept by stamp for the pair's fault row (`pipevision.io.pair_faults`).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from pipevision.io.pair_faults import joint_sample_problem
from pipevision.io.stamps import SampledSignal
from pipevision.io.topics import BagTopics

# messages(topic, ...) -> (topic, bag stamp, message) in bag order; errors as BagFormatError
Messages = Callable[..., Iterator[tuple[str, int, Any]]]


@dataclass
class BagSignals:
    """Joint angles, accelerations and camera_info stamps of one bag."""

    joints: SampledSignal | None = None  # (N, 7) arm joint angles [rad]; NaN rows: bad samples
    acc: SampledSignal | None = None  # (N, 3) linear acceleration, IMU axes [m/s^2]
    bad: dict[str, dict[int, str]] = field(default_factory=dict)  # topic -> {stamp: problem}
    info_stamps: dict[str, np.ndarray] = field(default_factory=dict)  # side -> sorted stamps
    info_half_period_ns: dict[str, int] = field(default_factory=dict)  # side -> median gap / 2


def header_stamp_ns(msg: Any, fallback_ns: int) -> int:
    """A message's header stamp [ns] (the bag stamp when the header's is zero)."""
    stamp = msg.header.stamp
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec) or int(fallback_ns)


def read_signals(
    messages: Messages, topics: BagTopics, joint_names: tuple[str, ...], with_imu: bool
) -> BagSignals:
    """Read the joint, IMU (when `with_imu`) and camera_info topics of a bag in one pass.

    A JointState without the arm's joints (another robot part) is not a sample; one with them
    whose values are unusable is a bad sample.
    """
    wanted = {
        topics.joints: "joints",
        topics.imu if with_imu else None: "imu",
        topics.left_info: "left",
        topics.right_info: "right",
    }
    wanted.pop(None, None)
    out = BagSignals()
    joints: tuple[list[int], list[np.ndarray]] = ([], [])
    acc: tuple[list[int], list[np.ndarray]] = ([], [])
    infos: dict[str, list[int]] = {"left": [], "right": []}
    for topic, t_bag, msg in messages(*[t for t in wanted if t is not None]):
        what, t = wanted[topic], header_stamp_ns(msg, t_bag)
        if what == "joints":
            names = [str(n) for n in msg.name]
            if names and not set(joint_names) <= set(names):
                continue  # not the arm's JointState (another part of the robot)
            position = np.asarray(msg.position, float).reshape(-1)
            problem = joint_sample_problem(names, position, joint_names)
            if problem:
                out.bad.setdefault(topic, {})[t] = problem
                q = np.full(len(joint_names), np.nan)
            elif names:
                index = {n: i for i, n in enumerate(names)}
                q = position[[index[n] for n in joint_names]]
            else:
                q = position
            joints[0].append(t)
            joints[1].append(q)
        elif what == "imu":
            a = msg.linear_acceleration
            v = np.array([a.x, a.y, a.z], float)
            if not np.all(np.isfinite(v)):
                out.bad.setdefault(topic, {})[t] = f"linear_acceleration is not finite ({v})"
            acc[0].append(t)
            acc[1].append(v)
        else:
            infos[what].append(t)
    out.joints = SampledSignal(*joints) if joints[0] else None
    out.acc = SampledSignal(*acc) if acc[0] else None
    out.info_stamps = {s: np.sort(np.asarray(v, np.int64)) for s, v in infos.items() if v}
    for side, stamps in out.info_stamps.items():
        gaps = np.diff(stamps)
        out.info_half_period_ns[side] = int(np.median(gaps) // 2) if gaps.size else 0
    return out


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
