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
    tracked = _rows(text, "| roi.mode | pipe |")
    assert [r[:2] for r in tracked][:1] == [["colour", "yellow"]]
    assert all(re.fullmatch(r"\d+/4", r[2]) and re.fullmatch(r"\d+/4", r[3]) for r in tracked)


def _bench():
    import importlib.util

    spec = importlib.util.spec_from_file_location(
        "bench_any_pipe", REPO / "tools" / "bench_any_pipe.py"
    )
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_tables_of_three_roi_modes_count_per_mode():
    bench = _bench()
    modes = ("colour", "shape", "auto")

    def rec(found: dict, detected: dict, ms: dict, **kw):
        return {
            "found": found,
            "detected": detected,
            "ms": ms,
            "stage": dict.fromkeys(modes, "ok"),
            **kw,
        }

    where = {"water": "clear", "floor": "tiles", "seed": 0}
    pipe = [
        rec({"colour": c == "yellow", "shape": True, "auto": True}, dict.fromkeys(modes, True),
            {"colour": 10.0, "shape": 30.0, "auto": 12.0}, colour=c, **where)
        for c in ("yellow", "black")
    ]  # fmt: skip
    free = [
        rec(dict.fromkeys(modes, False), {"colour": False, "shape": True, "auto": i == 0},
            {"colour": 10.0, "shape": 30.0, "auto": 30.0}, kind="tiles", water="clear",
            seed=5000 + i)
        for i in range(2)
    ]  # fmt: skip
    records = {"pipe": pipe, "free": free, "modes": modes, "default": "auto", "material": "matte"}
    text = bench.tables({**records, "wall_s": 1.0, "render_s": 0.5, "size": "646x482"})
    found = _rows(text, "| pipe |")
    assert found == [["yellow", "1/1", "1/1", "-"], ["black", "1/1", "1/1", "-"]]
    assert _rows(text, "| scene |")[-1] == ["all", "", "2", "1"]  # the default mode's (auto)
    assert "seeds 5000 " in text
    times = {r[0]: r for r in _rows(text, "| roi.mode |")}
    assert float(times["shape"][3]) == pytest.approx(3.0) and times["colour"][4] == "1/2"
    assert times["shape"][5] == "2/2" and float(times["auto"][3]) == pytest.approx(2.1)


def test_the_modes_come_from_roi_config(monkeypatch):
    import dataclasses

    bench = _bench()
    if "mode" not in {f.name for f in dataclasses.fields(bench.RoiConfig)}:
        assert bench.roi_modes() == (("colour",), "colour")

        @dataclasses.dataclass(frozen=True)
        class WithMode(bench.RoiConfig):
            mode: str = "auto"

        monkeypatch.setattr(bench, "RoiConfig", WithMode)
    modes, default = bench.roi_modes()
    assert modes == ("colour", "shape", "auto") and default in modes
