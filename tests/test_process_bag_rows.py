"""process-bag's rows are those of the plain loop: the bag read in order, one fresh pipeline.

Reading ahead (a reader thread, a decoding pool) and the rows' fast JSON must change nothing
but the timings (`diagnostics.times_ms`, left out of the comparison).
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from pipevision.calib_files import load_stereo
from pipevision.io.bags.motion import bag_motion
from pipevision.io.bags.source import BagSource
from pipevision.io.results import json_line, json_row, read_rows
from pipevision.json_types import plain_json
from pipevision.runs.bag_outputs import bag_outputs
from pipevision.runs.process_bag import ProcessBagConfig, process_bag
from pipevision.runs.processor_factory import pipeline_processor
from pipevision.sim.render.render_source import make_sample_bag


def _untimed(row: dict) -> dict:
    diagnostics = {k: v for k, v in row["diagnostics"].items() if k != "times_ms"}
    return {**row, "diagnostics": diagnostics}


@pytest.mark.parametrize(("fmt", "image"), [("ros1", "raw"), ("mcap", "compressed")])
def test_rows_equal_the_plain_loop_in_order(tmp_path, fmt, image):
    bag = make_sample_bag(tmp_path / f"b.{fmt}", 6, fmt=fmt, image=image, seed=3)
    cfg = ProcessBagConfig(out_dir=tmp_path / "out")
    report = process_bag(bag, pipeline_processor, cfg)
    assert report.complete and report.processed == 6
    out = bag_outputs(bag, cfg)
    rows = read_rows(out.rows)
    sha = report.calib_sha256
    probe = BagSource(bag)
    source = BagSource(
        bag,
        motion=bag_motion(probe.topics, cfg.imu_frame, out.calib),
        image_size=load_stereo(out.calib).left.size,
        opened=probe,
    )
    process = pipeline_processor(out.calib)
    plain = [
        json_row({**process.process(f).to_json(), "calib_sha256": sha}, f.stamp_ns, f.seq)
        for f in source
    ]
    plain = json.loads(json.dumps(plain))  # as read back
    assert [r["seq"] for r in rows] == list(range(6))
    assert [_untimed(r) for r in rows] == [_untimed(r) for r in plain]
    assert sum(r["detected"] for r in rows) >= 4  # a real comparison: poses in most rows


@pytest.mark.parametrize(
    "row",
    [
        {"stamp_ns": 1, "seq": 0, "detected": True, "axis_point": [0.1, -0.0, 1e-300]},
        {"x": np.arange(3), "y": np.float32(0.5), "b": np.bool_(False), "t": (1, 2.5)},
        {"radius": np.float64(np.nan), "d": {"k": [1.0, float("inf")]}},
        {"a": np.array([[1.0, np.nan], [2.0, 3.0]]), "n": None, "s": "é"},
        {"d": {1: "int key"}, "m": {"deep": {"deeper": np.int64(7)}}},
    ],
)
def test_json_line_is_the_plain_json_text(row):
    assert json_line(row) == json.dumps(plain_json(row), separators=(",", ":"))
