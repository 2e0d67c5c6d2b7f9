"""Frames read ahead: a reader thread, decoding in a pool, order and errors kept."""

from __future__ import annotations

import json
import threading
import time

import numpy as np
import pytest

from pipevision.errors import BagFormatError
from pipevision.io.bags.prefetch import prefetched, prefetched_pairs
from pipevision.io.bags.source import BagSource
from pipevision.runs.bag_outputs import bag_outputs
from pipevision.runs.process_bag import ProcessBagConfig, process_bag
from pipevision.runs.processor_factory import load_factory
from pipevision.sim.render.render_source import make_sample_bag


class _Pending:
    """A source of callables, as BagSource.pending(); records how many decode at once."""

    compressed = True  # decoded in the pool

    def __init__(self, n: int, fail_at: int | None = None, fail_decode: int | None = None):
        self.n, self.fail_at, self.fail_decode = n, fail_at, fail_decode
        self.running = 0
        self.most = 0
        self.lock = threading.Lock()

    def _decode(self, i: int, delay: float) -> int:
        with self.lock:
            self.running += 1
            self.most = max(self.most, self.running)
        time.sleep(delay)
        with self.lock:
            self.running -= 1
        if i == self.fail_decode:
            raise BagFormatError(f"pair {i} does not decode")
        return i

    def pending(self):
        rng = np.random.default_rng(0)
        for i in range(self.n):
            if i == self.fail_at:
                raise BagFormatError(f"truncated after {i}")
            delay = float(rng.uniform(0.0, 0.01))
            yield lambda i=i, d=delay: self._decode(i, d)

    def __iter__(self):
        return (f() for f in self.pending())


def test_pending_sources_decode_in_parallel_and_keep_their_order():
    src = _Pending(40)
    assert list(prefetched_pairs(src, depth=6, workers=3)) == list(range(40))
    assert src.most >= 2  # decoding overlapped


def test_errors_arrive_after_the_frames_read_before_them():
    got = []
    with pytest.raises(BagFormatError, match="truncated after 5"):
        for x in prefetched_pairs(_Pending(10, fail_at=5), depth=3):
            got.append(x)
    assert got == [0, 1, 2, 3, 4]
    got = []
    with pytest.raises(BagFormatError, match="pair 3 does not decode"):
        for x in prefetched_pairs(_Pending(10, fail_decode=3), depth=3):
            got.append(x)
    assert got == [0, 1, 2]


def test_plain_iterables_and_closing_early():
    assert list(prefetched(range(20), depth=2)) == list(range(20))
    it = prefetched_pairs(_Pending(10**6))  # closing stops the reader and the pool
    assert next(it) == 0
    it.close()


def test_a_bag_read_ahead_gives_the_same_frames_and_stats(tmp_path):
    bag = make_sample_bag(tmp_path / "jpeg", 3, fmt="mcap", image="compressed", seed=5)
    plain = BagSource(bag)
    ahead = BagSource(bag)
    a, b = list(plain), list(prefetched_pairs(ahead, depth=2, workers=2))
    assert [f.stamp_ns for f in a] == [f.stamp_ns for f in b]
    for fa, fb in zip(a, b, strict=True):
        assert np.array_equal(fa.left, fb.left) and np.array_equal(fa.right, fb.right)
    assert plain.stats == ahead.stats and ahead.stats["pairs"] == 3


@pytest.mark.parametrize("tracking", [True, False])
def test_process_bag_rows_say_which_mode_ran(tmp_path, tracking):
    bag = make_sample_bag(tmp_path / "raw", 3, fmt="mcap", image="raw", seed=6)
    cfg = ProcessBagConfig(out_dir=tmp_path / "out")
    report = process_bag(bag, load_factory(None, tracking=tracking), cfg)
    assert report.complete and report.processed == 3
    rows = [json.loads(x) for x in bag_outputs(bag, cfg).rows.read_text().splitlines()]
    modes = [r["diagnostics"]["mode"] for r in rows]
    assert modes[0] == "detect" and all(m in ("detect", "track") for m in modes)
    if not tracking:
        assert set(modes) == {"detect"} and all("fallback" not in r["diagnostics"] for r in rows)
    else:
        assert rows[0]["diagnostics"]["fallback"] == "no track"
    assert all(r["diagnostics"]["times_ms"]["total"] > 0 for r in rows)
