"""The bound the machine sets on process-bag, counted from its terms (docs/io.md).

Per pair: P the pipeline's CPU alone, O the command's other CPU on its main thread (the row, the
detection's JSON, the hand-over from the reader), R the reader thread's CPU (reading, stamp
matching, signals), D the decoding's CPU (raw: a view and the pair's checks; JPEG: cv2.imdecode
in a pool), G the part of R + D that holds the GIL (raw: all of it; JPEG: R, imdecode releases
it); F the per-bag cost (opening, calibration files, manifest, pose bag); c the cores the
process has (`available_cores`). N pairs cannot take less than

    F + warm-up + N * max(P + O + G, (P + O + R + D) / c)

seconds, the warm-up being the first pair's pipeline CPU beyond P (it detects without a track),
measured alone, and F measured in the run itself (before the first pair's pipeline starts,
after its last row). The main thread runs P + O and waits while a helper holds the GIL (counted
as if it never overlapped the pipeline's own GIL-held parts, so the bound is the looser for it),
and all threads together need P + O + R + D of CPU on c cores.
"""

from __future__ import annotations

import dataclasses
import hashlib
import os
import threading
import time
from collections.abc import Callable
from typing import Any


def nominal_cores() -> int:
    """The cores this process may run on (its affinity)."""
    if hasattr(os, "sched_getaffinity"):
        return max(1, len(os.sched_getaffinity(0)))
    return max(1, os.cpu_count() or 1)


def available_cores(seconds: float = 0.25) -> float:
    """The cores this process gets now: CPU / wall of one GIL-free busy thread per core.

    Each thread hashes a 4 MB buffer (hashlib releases the GIL); other processes' load shows
    as less than `nominal_cores()`.
    """
    buf = bytes(4 << 20)
    cpu = [0.0] * nominal_cores()
    end = time.perf_counter() + seconds

    def spin(k: int) -> None:
        c = time.thread_time()
        while time.perf_counter() < end:
            hashlib.sha256(buf).digest()
        cpu[k] = time.thread_time() - c

    t = time.perf_counter()
    threads = [threading.Thread(target=spin, args=(k,)) for k in range(len(cpu))]
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    return min(float(len(cpu)), sum(cpu) / (time.perf_counter() - t))


def read_decode_cpu(pending: Any, compressed: bool) -> tuple[float, float, float, int]:
    """(R, D, G) [s of CPU per pair] and the pairs, of a `BagSource.pending()` on this thread.

    From the first pair read to the last (the open and the first chunk are a per-bag cost).
    """
    decode, n, c = 0.0, 0, time.thread_time()
    for call in pending:
        d = time.thread_time()
        call()
        if n:
            decode += time.thread_time() - d
        else:
            c = time.thread_time()  # the first pair read and decoded
        n += 1
    k = max(1, n - 1)
    read, decode = (time.thread_time() - c - decode) / k, decode / k
    return read, decode, read if compressed else read + decode, n


class TimedProcessor:
    """A processor whose `process` calls are timed (CPU of the calling thread), else the same."""

    def __init__(self, process: Any) -> None:
        self.inner, self.cpu_s = process, 0.0
        self.first: float | None = None  # perf_counter at the first call

    @property
    def cfg(self) -> Any:
        """The inner processor's config."""
        return self.inner.cfg

    def process(self, frame: Any) -> Any:
        """The inner processor's detection of `frame`."""
        if self.first is None:
            self.first = time.perf_counter()
        c = time.thread_time()
        try:
            return self.inner.process(frame)
        finally:
            self.cpu_s += time.thread_time() - c


@dataclasses.dataclass
class Marks:
    """(wall, main thread CPU, process CPU, pipeline CPU) at each row process-bag wrote."""

    timed: list[TimedProcessor] = dataclasses.field(default_factory=list)
    rows: list[tuple[float, float, float, float]] = dataclasses.field(default_factory=list)

    def factory(self, make: Callable[[Any], Any]) -> Callable[[Any], TimedProcessor]:
        """`make`, its processors timed (the last one's CPU goes into the marks)."""

        def timed(calib: Any) -> TimedProcessor:
            self.timed.append(TimedProcessor(make(calib)))
            return self.timed[-1]

        return timed

    def row(self, _: int) -> None:
        """process-bag's progress callback: one mark per row."""
        cpu = self.timed[-1].cpu_s if self.timed else 0.0
        self.rows.append((time.perf_counter(), time.thread_time(), time.process_time(), cpu))

    def fixed(self, t0: float, t1: float) -> float:
        """The per-bag seconds of a run from `t0` to `t1`: before the first pair, after the last."""
        first = self.timed[-1].first if self.timed else None
        return (t1 - self.rows[-1][0]) + ((first if first is not None else t0) - t0)

    def steady(self) -> tuple[float, float, float, float]:
        """Per pair between the first and the last row: wall, main CPU, all CPU, pipeline CPU."""
        (w0, m0, a0, p0), (w1, m1, a1, p1) = self.rows[0], self.rows[-1]
        k = max(1, len(self.rows) - 1)
        return (w1 - w0) / k, (m1 - m0) / k, (a1 - a0) / k, (p1 - p0) / k


@dataclasses.dataclass(frozen=True)
class Terms:
    """The bound's terms [s per pair, F in s] and what was measured against them."""

    P: float  # the pipeline alone, CPU
    O: float  # noqa: E741  (the formula's letter) the command's other CPU on the main thread
    R: float  # reading
    D: float  # decoding
    G: float  # the GIL-held part of R + D
    F: float  # per bag [s]: before the first pair's pipeline, after the last row
    warm_up: float  # the first pair's pipeline CPU beyond P (it detects without a track) [s]
    c: float  # cores available
    n: int  # pairs
    pipeline_rate: float  # the pipeline alone, pairs per wall second
    whole_s: float  # the whole command's seconds

    @property
    def pair_s(self) -> float:
        """The least seconds per pair in steady state."""
        main = self.P + self.O + self.G
        return max(main, (self.P + self.O + self.R + self.D) / max(self.c, 1e-9))

    @property
    def bound_rate(self) -> float:
        """The most pairs per second of the whole command."""
        return self.n / (self.F + self.warm_up + self.n * self.pair_s)

    def row(self, name: str, nominal: int) -> str:
        """A markdown row: the terms in ms, the bound and the command against it."""
        ms = [f"{1e3 * v:.2f}" for v in (self.P, self.O, self.R, self.D, self.G)]
        whole = self.n / self.whole_s
        b, p = self.bound_rate, self.pipeline_rate
        return (
            f"| {name} | {' | '.join(ms)} | {self.F:.3f} + {self.warm_up:.3f} | "
            f"{self.c:.2f} of {nominal} | "
            f"{b / p:.2f} | {whole / p:.2f} | **{whole / b:.2f}** |"
        )


TABLE_HEADER = (
    "| bag | P [ms] | O [ms] | R [ms] | D [ms] | G [ms] | F + warm-up [s] | cores "
    "| bound / pipeline | whole / pipeline | whole / bound |\n" + "|---" * 11 + "|"
)
