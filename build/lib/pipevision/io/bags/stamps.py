"""Time alignment of bag messages: left/right pairing by stamp, and sampled signals at a stamp."""

from __future__ import annotations

from collections import deque
from typing import Any

import numpy as np


class StampMatcher:
    """Pairs left and right messages whose header stamps differ by at most `tolerance_ns`.

    Messages are pushed in bag order; each side's stamps are expected to increase. A message is
    given up as unmatched once the other side has moved more than the tolerance past it (or
    `max_pending` newer ones wait on its side). With a tolerance below half the frame period a
    match is unique, so the greedy pairing equals the optimal one.

    Attributes:
        unmatched: [left, right] messages that found no partner (final after `finish`).
        n_pairs: pairs returned so far.
    """

    def __init__(self, tolerance_ns: int, max_pending: int = 64) -> None:
        if tolerance_ns < 0:
            raise ValueError(f"tolerance_ns must be >= 0, got {tolerance_ns}")
        self.tolerance_ns = int(tolerance_ns)
        self.max_pending = max_pending
        self._pending: tuple[deque[tuple[int, Any]], deque[tuple[int, Any]]] = (deque(), deque())
        self.unmatched = [0, 0]
        self.n_pairs = 0

    def _drop_older(self, side: int, stamp_ns: int) -> None:
        q = self._pending[side]
        while q and q[0][0] < stamp_ns:
            q.popleft()
            self.unmatched[side] += 1

    def push(self, side: int, stamp_ns: int, item: Any) -> tuple[int, Any, Any] | None:
        """Add a message of `side` (0 left, 1 right); returns (left stamp, left, right) or None."""
        other = 1 - side
        q = self._pending[other]
        best = min(range(len(q)), key=lambda i: abs(q[i][0] - stamp_ns), default=None)
        if best is not None and abs(q[best][0] - stamp_ns) <= self.tolerance_ns:
            t_other, other_item = q[best]
            del q[best]
            self._drop_older(other, t_other)  # the other side moved on: older ones never match
            self._drop_older(side, stamp_ns - self.tolerance_ns)
            self.n_pairs += 1
            if side == 0:
                return stamp_ns, item, other_item
            return t_other, other_item, item
        self._drop_older(other, stamp_ns - self.tolerance_ns)
        mine = self._pending[side]
        mine.append((stamp_ns, item))
        if len(mine) > self.max_pending:
            mine.popleft()
            self.unmatched[side] += 1
        return None

    def finish(self) -> None:
        """Count what still waits as unmatched (call at the end of the bag)."""
        for side in (0, 1):
            self.unmatched[side] += len(self._pending[side])
            self._pending[side].clear()


class SampledSignal:
    """A signal sampled at increasing stamps (joint angles, accelerations), queried at a stamp.

    Args:
        stamps_ns: (N,) sample stamps [ns], any order (sorted here).
        values: (N, k) samples.
    """

    def __init__(self, stamps_ns: np.ndarray | list[int], values: np.ndarray | list[Any]) -> None:
        t = np.asarray(stamps_ns, dtype=np.int64).reshape(-1)
        v = np.asarray(values, dtype=float).reshape(t.size, -1)
        order = np.argsort(t, kind="stable")
        self.stamps_ns, self.values = t[order], v[order]

    @classmethod
    def presorted(cls, stamps_ns: np.ndarray, values: np.ndarray) -> SampledSignal:
        """The signal of (N,) int64 stamps already in order and (N, k) float values, uncopied."""
        sig = cls.__new__(cls)
        sig.stamps_ns, sig.values = stamps_ns, values
        return sig

    def __len__(self) -> int:
        return int(self.stamps_ns.size)

    def interpolate(self, stamp_ns: int, max_gap_ns: int) -> np.ndarray | None:
        """Linear interpolation at `stamp_ns`; None when no sample lies within `max_gap_ns`.

        Outside the sampled span the nearest sample is held (if within the gap).
        """
        t = self.stamps_ns
        if t.size == 0:
            return None
        i = int(np.searchsorted(t, stamp_ns))
        if i < t.size and int(t[i]) == stamp_ns:  # a sample at the stamp: its neighbours unused
            return self.values[i].copy()
        if 0 < i < t.size:
            t0, t1 = int(t[i - 1]), int(t[i])
            if min(stamp_ns - t0, t1 - stamp_ns) > max_gap_ns:
                return None
            w = (stamp_ns - t0) / (t1 - t0) if t1 > t0 else 0.0
            return (1.0 - w) * self.values[i - 1] + w * self.values[i]
        j = 0 if i == 0 else t.size - 1
        return self.values[j].copy() if abs(int(t[j]) - stamp_ns) <= max_gap_ns else None

    def mean_around(self, stamp_ns: int, half_window_ns: int) -> np.ndarray | None:
        """Mean of the samples within +-half_window_ns of `stamp_ns` (None when there are none)."""
        lo = np.searchsorted(self.stamps_ns, stamp_ns - half_window_ns, side="left")
        hi = np.searchsorted(self.stamps_ns, stamp_ns + half_window_ns, side="right")
        return self.values[lo:hi].mean(axis=0) if hi > lo else None
