"""Per-pair faults of a bag: a pair that cannot be processed is skipped, with its reason in a row.

A fault belongs to one stereo pair and does not stop the bag: NaN (or a wrong count of values) in
the JointState or Imu sample the pair's joints or gravity come from, an image that does not
decode, a camera_info missing for an image on a topic that has one per image, or images of a size
the calibration is not for. `BagSource.pairs()` yields a `PairFault` in the pair's place; the
results row of a fault is `fault_result(fault)`: `detected: false`, no pose, and
`diagnostics.reason` naming the topic and the stamp (`diagnostics.fault` holds them as fields).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

FAULT_STAGE = "input"  # diagnostics.failed_stage of a fault row


@dataclass(frozen=True)
class PairFault:
    """Why the pair at `stamp_ns` was skipped."""

    stamp_ns: int  # the pair's (left image's) stamp [ns]
    seq: int  # index of the pair in the bag, from 0
    topic: str  # the topic whose message is at fault
    topic_stamp_ns: int  # that message's stamp [ns]
    kind: str  # "joints", "imu", "image", "camera_info", "image_size"
    reason: str  # what is wrong, naming the topic and the stamp
    source: str = ""  # the bag

    def to_json(self) -> dict[str, Any]:
        """The fault's fields (the row's `diagnostics.fault`)."""
        return {
            "kind": self.kind,
            "topic": self.topic,
            "topic_stamp_ns": self.topic_stamp_ns,
            "stamp_ns": self.stamp_ns,
        }


def fault_result(fault: PairFault) -> dict[str, Any]:
    """The `detect --json`-shaped result of a skipped pair: nothing detected, the reason given."""
    return {
        "detected": False,
        "axis_point": None,
        "axis_dir": None,
        "end_point": None,
        "T_cam_pipe": None,
        "radius": None,
        "diagnostics": {
            "failed_stage": FAULT_STAGE,
            "reason": fault.reason,
            "fault": fault.to_json(),
        },
    }


def row_fault(row: Mapping[str, Any]) -> dict[str, Any] | None:
    """`diagnostics.fault` of a results row, or None when the pair was processed."""
    diag = row.get("diagnostics")
    fault = diag.get("fault") if isinstance(diag, Mapping) else None
    return fault if isinstance(fault, dict) else None


def nearest_reason(bad: Mapping[int, str] | None, stamp_ns: int) -> tuple[int, str]:
    """The bad sample (stamp, reason) nearest to `stamp_ns`."""
    if not bad:
        return stamp_ns, "the value interpolated at this stamp is not finite"
    t = min(bad, key=lambda s: abs(s - stamp_ns))
    return t, bad[t]


def joint_sample_problem(names: list[str], position: np.ndarray, wanted: tuple[str, ...]) -> str:
    """What is wrong with a JointState's arm positions ("" when they are usable)."""
    if names and position.size != len(names):
        return f"{position.size} position values for {len(names)} names"
    if not names:
        if position.size != len(wanted):
            return f"{position.size} unnamed position values, expected {len(wanted)}"
        picked = position
    else:
        index = {n: i for i, n in enumerate(names)}
        picked = position[[index[n] for n in wanted]]
    bad = [n for n, v in zip(wanted, picked, strict=True) if not np.isfinite(v)]
    return f"position of {', '.join(bad)} is not finite ({picked.tolist()})" if bad else ""


def has_stamp_near(stamps_ns: np.ndarray, stamp_ns: int, tolerance_ns: int) -> bool:
    """True when a sorted array of stamps holds one within `tolerance_ns` of `stamp_ns`."""
    i = int(np.searchsorted(stamps_ns, stamp_ns))
    near = [int(stamps_ns[j]) for j in (i - 1, i) if 0 <= j < stamps_ns.size]
    return any(abs(s - stamp_ns) <= tolerance_ns for s in near)
