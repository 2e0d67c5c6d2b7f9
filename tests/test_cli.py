"""The `pipevision` command line: every subcommand's help, and one real run of each cheap one.

render, detect, calibrate stereo, process-bag, stream and view run for real here at low
resolution (a rendered 323x241 pair, a synthetic 320x240 board set, a 2-pair bag). demo and
sim run whole closed-loop trials (a minute or more each): their real runs are in
tests/test_mission_trial.py; here the command is checked to hand its parsed values to the
library and to turn the result into the exit code. Wrong inputs: tests/test_cli_errors.py.
"""

from __future__ import annotations

import json
from types import SimpleNamespace

import numpy as np
import pytest

from pipevision.calib_files import load_stereo
from pipevision.cli import build_parser, main

SUBCOMMANDS = (
    ["render"], ["detect"], ["demo"], ["sim"], ["sim", "trial"], ["sim", "campaign"],
    ["calibrate"], ["calibrate", "stereo"], ["calibrate", "system"], ["process-bag"],
    ["stream"], ["view"], ["config"], ["tune"],
)  # fmt: skip


def test_parser_knows_every_subcommand():
    sub = next(a for a in build_parser()._actions if a.dest == "command")
    assert set(sub.choices) == {
        "render", "detect", "demo", "sim", "control", "calibrate", "process-bag", "stream", "view",
        "config", "tune",
    }  # fmt: skip


def test_top_level_help_lists_every_subcommand_and_the_exit_codes(capsys):
    assert main(["--help"]) == 0
    out = capsys.readouterr().out
    for name in ("render", "detect", "demo", "sim", "control", "calibrate", "process-bag",
                 "stream", "view", "config"):  # fmt: skip
        assert name in out
    assert "exit codes" in out and "70 internal error" in out


@pytest.mark.parametrize("words", SUBCOMMANDS, ids=[" ".join(w) for w in SUBCOMMANDS])
def test_each_subcommand_has_help(words, capsys):
    assert main([*words, "--help"]) == 0
    out = capsys.readouterr().out
    assert out.startswith(f"usage: pipevision {' '.join(words)}")


def test_no_command_prints_help_and_fails(capsys):
    assert main([]) == 2
    assert "usage: pipevision" in capsys.readouterr().out


@pytest.fixture(scope="module")
def pair(cli_pair):
    return cli_pair


def test_render_writes_images_truth_and_calibration(pair):
    import cv2

    left, right = cv2.imread(str(pair / "left.png")), cv2.imread(str(pair / "right.png"))
    assert left.shape == right.shape == (241, 323, 3)
    truth = json.loads((pair / "truth.json").read_text())
    T = np.array(truth["pipes"][0]["T_cam_pipe"])
    assert T.shape == (4, 4) and np.allclose(T[:3, :3].T @ T[:3, :3], np.eye(3))
    rig = load_stereo(pair / "calib")
    assert (rig.left.width, rig.left.height) == (323, 241)
    mask = cv2.imread(str(pair / "left_pipe_mask.png"), cv2.IMREAD_GRAYSCALE)
    assert (mask > 0).sum() == truth["pipes"][0]["pixels_left"] > 100


def test_detect_with_negative_gravity_finds_the_rendered_pipe(pair, tmp_path, capsys):
    truth = json.loads((pair / "truth.json").read_text())
    g = np.asarray(truth["gravity_cam"], float) + [-0.03, 0, 0]  # tilted a little: gx < 0
    g_text = ",".join(f"{x:.6f}" for x in g / np.linalg.norm(g))
    assert g_text.startswith("-")  # the value starts with '-': the space form must work
    rrd = tmp_path / "d.rrd"
    code = main(["detect", "--calib", str(pair / "calib"), str(pair / "left.png"),
                 str(pair / "right.png"), "--gravity", g_text, "--json",
                 "--rerun", str(rrd)])  # fmt: skip
    assert code == 0
    doc = json.loads(capsys.readouterr().out)
    axis_true = np.asarray(truth["pipes"][0]["axis_dir"])
    angle = np.degrees(np.arccos(min(1.0, abs(np.dot(doc["axis_dir"], axis_true)))))
    assert doc["detected"] and angle < 2.0
    assert np.array(doc["T_cam_pipe"]).shape == (4, 4)
    # view: the recording detect wrote verifies
    assert main(["view", str(rrd), "--verify"]) == 0


def test_detect_prints_a_human_summary(pair, capsys):
    code = main(["detect", "--calib", str(pair / "calib"), str(pair / "left.png"),
                 str(pair / "right.png")])  # fmt: skip
    assert code == 0
    out = capsys.readouterr().out
    assert out.startswith("pipe axis through") and "T_cam_pipe: no gravity" in out


def test_stream_render_publishes_with_the_pipeline(capsys):
    code = main(["stream", "render", "--n", "2", "--scale", "0.25", "--start-delay", "0",
                 "--endpoint", "tcp://127.0.0.1:*"])  # fmt: skip
    out = capsys.readouterr().out
    assert code == 0 and "publishing poses on tcp://127.0.0.1:" in out
    assert out.strip().splitlines()[-1].startswith("2 frames, ")


def test_process_bag_runs_the_pipeline_over_a_small_bag(tmp_path, capsys):
    from pipevision.sim.render.render_source import make_sample_bag

    bag = make_sample_bag(tmp_path / "s.bag", 2, fmt="ros1", scale=0.25, seed=1)
    code = main(["process-bag", str(bag), "--out", str(tmp_path / "out"), "--no-progress"])
    out = capsys.readouterr().out
    assert code == 0, out
    assert "2 pairs (2 new, 0 resumed)" in out
    rows = (tmp_path / "out").glob("*.jsonl")
    assert sum(len(p.read_text().splitlines()) for p in rows) == 2


def test_calibrate_stereo_on_a_synthetic_board_set(tmp_path, capsys):
    from pipevision.calibration.board_images import (
        SyntheticSetConfig,
        board_views,
        write_board_stereo_set,
    )
    from pipevision.camera import CameraModel
    from pipevision.stereo import StereoRig
    from pipevision.transforms import make_T

    cfg = SyntheticSetConfig(cols=7, rows=5, square_m=0.03, range_m=(0.3, 0.45), max_tilt_deg=45)
    K = np.array([[300.0, 0, 160], [0, 300, 120], [0, 0, 1]])
    cam = CameraModel(320, 240, K, [0.0] * 5, "plumb_bob", "c")
    rig = StereoRig(cam, cam, make_T(np.eye(3), [-0.1, 0, 0]))
    rng = np.random.default_rng(5)
    folder = tmp_path / "run[1]"  # brackets in the folder: taken literally
    write_board_stereo_set(rig, board_views(rig, cfg, 6, rng), cfg, folder, rng)
    code = main(["calibrate", "stereo", "--left", str(folder / "left_*.png"),
                 "--right", str(folder / "right_*.png"), "--pattern", "7x5", "--square", "0.03",
                 "--out", str(tmp_path / "cal"), "--no-progress", "--workers", "1"])  # fmt: skip
    assert code == 0, capsys.readouterr().err
    assert "6 of 6 pairs used" in capsys.readouterr().out
    assert load_stereo(tmp_path / "cal").baseline == pytest.approx(0.1, abs=0.003)


def test_demo_hands_its_values_to_run_demo_and_exits_by_the_result(monkeypatch, capsys):
    import pipevision.runs.demo as demo

    seen = {}

    def fake(out, condition, seed, scale, perception, record):
        seen.update(out=out, condition=condition, seed=seed, scale=scale, perception=perception,
                    record=record)  # fmt: skip
        return demo.DemoOutput(SimpleNamespace(success=True), "perception truth: grasped")

    monkeypatch.setattr(demo, "run_demo", fake)
    assert main(["demo", "--seed", "4", "--scale", "0.25", "--perception", "truth",
                 "--no-record", "--out", "o"]) == 0  # fmt: skip
    assert seen == {"out": "o", "condition": "dvl_filtered_compensation", "seed": 4,
                    "scale": 0.25, "perception": "truth", "record": False}  # fmt: skip
    assert "grasped" in capsys.readouterr().out


@pytest.mark.parametrize("success, code", [(True, 0), (False, 1)])
def test_sim_trial_exits_by_the_trial_result(monkeypatch, capsys, success, code):
    import pipevision.mission.loop as loop

    seen = {}

    def fake(condition, config, recorder=None):
        seen.update(condition=condition, config=config)
        return SimpleNamespace(success=success, summary=lambda: "summary", recording=None)

    monkeypatch.setattr(loop, "closed_loop", fake)
    argv = ["sim", "trial", "--condition", "no_dvl_no_compensation", "--seed", "3",
            "--vision-rate", "5", "--scale", "0.25"]  # fmt: skip
    assert main(argv) == code
    cfg = seen["config"]
    assert seen["condition"] == "no_dvl_no_compensation"
    assert (cfg.seed, cfg.vision_rate_hz, cfg.image_scale) == (3, 5.0, 0.25)


def test_sim_campaign_hands_its_values_to_run_campaign(monkeypatch, tmp_path, capsys):
    import pipevision.runs.campaign as campaign

    seen = {}

    def fake(out, names, n, seed, workers, config, progress, schemes=None, **kw):
        seen.update(out=out, names=names, n=n, seed=seed, workers=workers, schemes=schemes)
        seen.update(kw)
        p = tmp_path / "c"
        return SimpleNamespace(table="| table |", wall_s=6.0, csv_path=p, table_path=p,
                               plot_path=p)  # fmt: skip

    monkeypatch.setattr(campaign, "run_campaign", fake)
    argv = ["sim", "campaign", "--conditions", "bad_visibility_manual,no_dvl_no_compensation",
            "--n", "3", "--seed", "7", "--workers", "1", "--out", str(tmp_path / "c")]  # fmt: skip
    assert main(argv) == 0
    assert seen == {"out": str(tmp_path / "c"), "n": 3, "seed": 7, "workers": 1,
                    "names": ["bad_visibility_manual", "no_dvl_no_compensation"],
                    "schemes": ["icat"], "scheduler": None, "resume": True,
                    "show_progress": True}  # fmt: skip
    assert "| table |" in capsys.readouterr().out
    argv = ["sim", "campaign", "--conditions", "no_dvl_no_compensation", "--schemes",
            "sequential,icat", "--start", "over_pipe", "--out", str(tmp_path / "c")]  # fmt: skip
    assert main(argv) == 0
    (cond,) = seen["names"]
    assert (cond.name, cond.start, cond.dvl) == (
        "no_dvl_no_compensation_over_pipe",
        "over_pipe",
        False,
    )
    assert seen["schemes"] == ["sequential", "icat"]
    argv = ["sim", "campaign", "--scheduler", "tcp://10.0.0.5:8786", "--no-resume",
            "--no-progress", "--out", str(tmp_path / "c")]  # fmt: skip
    assert main(argv) == 0
    assert (seen["scheduler"], seen["resume"], seen["show_progress"]) == (
        "tcp://10.0.0.5:8786",
        False,
        False,
    )
