"""`pipevision demo --processes`: the demo's grasp with three processes on loopback (issue 17).

The parts are started through the public command (`python -m pipevision sim plant | stream
sim:EP | control`), bounded in time and stopped by PID. To stay near a minute, the demo's seed
and condition start over the pipe and end at the grasp (`--start over_pipe --end-at-grasp`, as
`pipevision sim trial` has them) at 162x120; README's tour runs the full demo at 646x482.
"""

from __future__ import annotations

import io
import json
import os

import numpy as np
import pytest

from pipevision.mission.conditions import DEFAULT_CONDITION
from pipevision.runs.processes import format_summary, run_demo_processes


@pytest.mark.slow
def test_three_process_demo_grasps_the_demo_seed(tmp_path) -> None:  # noqa: ANN001
    progress = io.StringIO()
    text, success = run_demo_processes(
        tmp_path, seed=0, scale=0.125, condition=DEFAULT_CONDITION, rate=0.5, stream=progress,
        timeout_s=150.0, start="over_pipe", end_at_grasp=True,
    )  # fmt: skip
    doc = json.loads((tmp_path / "processes.json").read_text())
    for pid in doc["pids"].values():  # every part was stopped
        with pytest.raises(ProcessLookupError):
            os.kill(pid, 0)
    assert success, text
    assert text.splitlines()[1].startswith("SUCCESS"), text
    ctrl, plant = doc["control"], doc["plant"]
    # the plant's truth: the gripper closed near the pipe axis, and holds it
    assert plant["ee_error_m"] < 0.05 and plant["held"], plant
    assert 0 < ctrl["t_grasped_s"] < 40.0
    assert ctrl["poses_accepted"] > 20 and ctrl["poses_dropped"] == 0
    # each link of the latency chain was measured, and the sum is the end-to-end time
    lat = plant["latency"]
    assert set(lat) == {"render_to_pose", "pose_to_ref", "ref_to_applied", "render_to_applied"}
    assert all(v[0] > 0 and v[2] > 5 for v in lat.values())
    assert "render -> pose" in text and "frames" in doc["vision"]
    assert "t =" in progress.getvalue() and "pairs" in progress.getvalue()
    # the recording holds every link's latency per pose, the same numbers as the table
    from pipevision.io.rerun.view import verify_recording

    rrd = tmp_path / "processes.rrd"
    assert doc["recording"] == str(rrd) and verify_recording(rrd)[0]
    chain = np.asarray(plant["chain_ns"], float)
    assert len(chain) == lat["render_to_applied"][2]
    end_to_end = np.median(chain[:, 3] - chain[:, 0]) * 1e-9
    assert end_to_end == pytest.approx(lat["render_to_applied"][0], abs=1e-6)  # ns in float64


def test_summary_names_the_part_that_gave_none_and_why() -> None:
    err = "pipevision control: error: cannot bind the refs publisher to tcp://127.0.0.1:1"
    text = format_summary(None, None, DEFAULT_CONDITION, 0, 0.125, None, {"control": err})
    assert "FAILED: the controller gave no summary" in text and err in text


@pytest.mark.parametrize("success, code", [(True, 0), (False, 1)])
def test_demo_processes_hands_its_values_on_and_exits_by_the_result(
    monkeypatch, tmp_path, capsys, success, code
) -> None:  # noqa: ANN001
    import pipevision.runs.processes as processes
    from pipevision.cli import main

    seen = {}

    def fake(out, seed, scale, condition, rate, record):  # noqa: ANN001, ANN202
        seen.update(out=out, seed=seed, scale=scale, condition=condition, rate=rate, record=record)
        return "the summary", success

    monkeypatch.setattr(processes, "run_demo_processes", fake)
    argv = ["demo", "--processes", "--seed", "3", "--scale", "0.25", "--rate", "0.5",
            "--out", str(tmp_path)]  # fmt: skip
    assert main(argv) == code
    assert seen == {"out": str(tmp_path), "seed": 3, "scale": 0.25,
                    "condition": DEFAULT_CONDITION, "rate": 0.5, "record": True}  # fmt: skip
    assert "the summary" in capsys.readouterr().out
