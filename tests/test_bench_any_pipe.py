"""tools/bench_any_pipe.py --quick: its tables' structure, and that false detections are counted.

The detection rates themselves are not asserted here (the colour-free detector is in progress);
the benchmark's full run reports them (docs/detection.md).
"""

from __future__ import annotations

import re
import subprocess
import sys

import pytest
from conftest import REPO

from pipevision.sim.render.materials import PIPE_COLOURS


def _rows(text: str, header_start: str) -> list[list[str]]:
    """The body rows of the Markdown table whose header begins with header_start, as cells."""
    lines = text.splitlines()
    i = next(k for k, line in enumerate(lines) if line.startswith(header_start))
    rows = []
    for line in lines[i + 2 :]:
        if not line.startswith("|"):
            break
        rows.append([c.strip() for c in line.strip("|").split("|")])
    return rows


@pytest.mark.slow
def test_quick_benchmark_tables(tmp_path):
    out = tmp_path / "any_pipe.md"
    tool = REPO / "tools" / "bench_any_pipe.py"
    run = subprocess.run(
        [sys.executable, str(tool), "--quick", "--out", str(out)],
        capture_output=True, text=True, timeout=900, cwd=REPO,
    )  # fmt: skip
    assert run.returncode == 0, run.stderr[-2000:]
    text = out.read_text()
    assert text.strip() == run.stdout.strip()
    found = _rows(text, "| pipe |")
    assert [r[0] for r in found] == list(PIPE_COLOURS)
    for r in found:
        assert re.fullmatch(r"\d+/1", r[1]) and re.fullmatch(r"\d+/1", r[2]), r
    free = _rows(text, "| scene |")
    assert free[-1][0] == "all" and int(free[-1][2]) == len(free) - 1 == 8
    assert int(free[-1][3]) == sum(int(r[3]) for r in free[:-1])  # false detections, counted
    assert all(0 <= int(r[3]) <= int(r[2]) for r in free)
    times = _rows(text, "| roi.mode |")
    assert times[0][0] == "colour" and float(times[0][3]) == pytest.approx(1.0)
    assert {r[0] for r in times} in ({"colour"}, {"colour", "shape", "auto"})
    for r in times:
        assert float(r[1]) > 0 and re.fullmatch(r"\d+/8", r[4]) and re.fullmatch(r"\d+/8", r[5])
