"""Result rows: JSON-lines and CSV round trips, flattening, resume after a torn write."""

from __future__ import annotations

import numpy as np
import pytest

from pipevision.errors import PipevisionError
from pipevision.io.results import (
    CSV_COLUMNS,
    ResultsWriter,
    json_row,
    pose_row,
    read_rows,
    unflatten_row,
)
from pipevision.transforms import make_T, rot_x, rot_z


def _results(n: int, seed: int = 0) -> list[dict]:
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        d = rng.normal(size=3)
        seen = i % 3 != 2
        T = make_T(rot_z(rng.uniform(-3, 3)) @ rot_x(rng.uniform(-3, 3)), rng.normal(size=3))
        out.append(
            {
                "detected": seen,
                "axis_point": rng.normal(size=3) if seen else None,
                "axis_dir": d / np.linalg.norm(d) if seen else None,
                "end_point": rng.normal(size=3) if i % 2 == 0 and seen else None,
                "T_cam_pipe": T if i % 2 == 0 and seen else None,
                "radius": 0.05,
                "diagnostics": {
                    "failed_stage": None if seen else "left",
                    "times_ms": {"roi": 1.5 * i},
                },
            }
        )
    return out


def _same(a: dict, b: dict) -> None:
    assert a.keys() == b.keys()
    for k in a:
        if isinstance(a[k], list):
            np.testing.assert_array_equal(np.asarray(a[k], float), np.asarray(b[k], float))
        else:
            assert a[k] == b[k], k


@pytest.mark.parametrize("suffix", [".jsonl", ".csv"])
def test_rows_round_trip_exactly(tmp_path, suffix):
    results = _results(9)
    path = tmp_path / f"rows{suffix}"
    with ResultsWriter(path) as w:
        for i, r in enumerate(results):
            w.write(r, 1000 + i, i)
    written = [json_row(r, 1000 + i, i) for i, r in enumerate(results)]
    back = read_rows(path)
    assert len(back) == 9
    for a, b in zip(written, back, strict=True):
        _same(a, b)  # float repr round-trips every bit


def test_csv_flattening_names_and_empty_cells():
    r = json_row(_results(1)[0], 5, 0)
    row = pose_row(r)
    assert tuple(row) == CSV_COLUMNS
    T = np.asarray(r["T_cam_pipe"])
    assert (
        float(row["T_cam_pipe_12"]) == T[1, 2] and float(row["axis_point_y"]) == r["axis_point"][1]
    )
    none = pose_row(
        {"stamp_ns": 1, "seq": 0, "detected": False, "T_cam_pipe": None, "extra_key": [1, 2]}
    )
    assert (
        none["T_cam_pipe_00"] == ""
        and none["axis_dir_x"] == ""
        and none["extra"] == '{"extra_key":[1,2]}'
    )
    back = unflatten_row({k: str(v) for k, v in none.items()})
    assert back["T_cam_pipe"] is None and back["extra_key"] == [1, 2] and back["detected"] is False


def test_nan_and_numpy_types_become_json():
    r = json_row(
        {"detected": np.bool_(True), "radius": np.float32(np.nan), "x": np.arange(2)}, 1, 2
    )
    assert r == {"stamp_ns": 1, "seq": 2, "detected": True, "radius": None, "x": [0, 1]}


@pytest.mark.parametrize("suffix", [".jsonl", ".csv"])
def test_resume_keeps_rows_and_drops_a_torn_line(tmp_path, suffix):
    path = tmp_path / f"r{suffix}"
    results = _results(5)
    with ResultsWriter(path) as w:
        for i in range(3):
            w.write(results[i], 10 * i, i)
    with path.open("a") as f:
        f.write("30,3,Tru")  # killed mid-row
    with ResultsWriter(path, resume=True) as w:
        assert w.done == {0, 10, 20}
        for i in range(3, 5):
            w.write(results[i], 10 * i, i)
    assert [r["stamp_ns"] for r in read_rows(path)] == [0, 10, 20, 30, 40]
    with ResultsWriter(path, resume=False) as w:
        assert w.done == set()
    assert read_rows(path) == []


def test_bad_files_say_what_is_wrong(tmp_path):
    with pytest.raises(PipevisionError, match="unknown results format '.txt'"):
        ResultsWriter(tmp_path / "r.txt")
    bad = tmp_path / "r.csv"
    bad.write_text("a,b\n1,2\n")
    with pytest.raises(PipevisionError, match="not a pipevision results file"):
        ResultsWriter(bad)
    with pytest.raises(PipevisionError, match="not found"):
        read_rows(tmp_path / "none.jsonl")
