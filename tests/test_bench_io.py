"""tools/bench_io.py at its smallest run, and the bound's arithmetic (tools/io_bound.py).

The timings are not asserted (a few pairs each): the bench's full run reports them (docs/io.md).
"""

from __future__ import annotations

import subprocess
import sys

import pytest
from conftest import REPO

sys.path.insert(0, str(REPO / "tools"))
from io_bound import TABLE_HEADER, Terms  # noqa: E402


def _terms(**kw: float) -> Terms:
    base = dict(P=0.006, O=0.001, R=0.001, D=0.0, G=0.001, F=0.1, warm_up=0.01, c=2.0)
    base.update(kw)
    return Terms(**base, n=100, pipeline_rate=100.0, whole_s=1.0)


def test_the_bound_is_the_main_thread_or_the_cpu_whichever_is_slower():
    main = _terms()  # the main thread: P + O + G = 8 ms beside (P + O + R + D) / 2 = 4 ms
    assert main.pair_s == pytest.approx(0.008)
    assert main.bound_rate == pytest.approx(100 / (0.1 + 0.01 + 100 * 0.008))
    cpu = _terms(D=0.012, G=0.001)  # JPEG: (6 + 1 + 1 + 12) / 2 = 10 ms
    assert cpu.pair_s == pytest.approx(0.010)
    assert _terms(D=0.012, c=1.0).pair_s == pytest.approx(0.020)  # one core free: the sum


def test_bench_prints_the_bound_per_bag_kind():
    run = subprocess.run(
        [sys.executable, str(REPO / "tools" / "bench_io.py"), "--n", "2", "--scale", "0.25",
         "--arm", "still", "--messages", "20"],
        capture_output=True, text=True, timeout=600, cwd=REPO,
    )  # fmt: skip
    assert run.returncode == 0, run.stderr[-2000:]
    lines = run.stdout.splitlines()
    i = lines.index(TABLE_HEADER.splitlines()[0])
    rows = [line.strip("|").split("|") for line in lines[i + 2 : i + 5]]
    assert [r[0].split(",")[0].strip() for r in rows] == ["ros1_raw.bag", "mcap_raw", "mcap_jpeg"]
    for r in rows:
        cells = [c.strip().strip("*") for c in r[1:]]
        assert all(float(c) >= 0 for c in cells[:5])  # P, O, R, D, G in ms
        assert float(cells[-1]) > 0 and float(cells[-3]) > 0  # whole / bound, bound / pipeline
