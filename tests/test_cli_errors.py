"""Every wrong input gets a message and a documented exit code, never a traceback.

The cases are the table in tests/cli_cases.py (the same table docs/reliability.md shows,
written there by tools/make_reliability_table.py).
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
from cli_cases import (
    CASES,
    TABLE_HEAD,
    Case,
    Outcome,
    doc_message,
    make_fixtures,
    markdown_row,
    run_case,
)

REPO = Path(__file__).resolve().parents[1]
FAST = [c for c in CASES if not c.render]
RENDERED = [c for c in CASES if c.render]


@pytest.fixture(scope="module")
def fixtures(tmp_path_factory):
    """Blank images and a real calibration: enough for every case that does not detect."""
    return make_fixtures(tmp_path_factory.mktemp("cli_fixtures"), render=False)


@pytest.fixture(scope="module")
def rendered_fixtures(tmp_path_factory):
    """A rendered pair with the pipe in view."""
    return make_fixtures(tmp_path_factory.mktemp("cli_rendered"), render=True)


def _run(case: Case, fixtures: dict[str, str], tmp: Path) -> tuple[Outcome, str]:
    outcome = run_case(case, fixtures, tmp)
    return outcome, doc_message(outcome, fixtures, tmp)


def _check(case: Case, outcome: Outcome, tmp: Path) -> None:
    assert outcome.code == case.code, (outcome.stdout, outcome.stderr)
    if case.code == 2:  # a usage error stops before anything is written (no empty rows file)
        assert not [p for p in tmp.iterdir() if p.name != "busy.ipc"], list(tmp.iterdir())
    assert "Traceback" not in outcome.stderr
    if case.code == 0:
        assert all(w in outcome.stdout for w in case.words), outcome.stdout
        return
    missing = [w for w in case.words if w.lower() not in outcome.text.lower()]
    assert not missing, f"{missing} not in {outcome.text!r}"
    assert all(w in outcome.stdout for w in case.stdout), outcome.stdout


def _check_doc_row(case: Case, message: str) -> None:
    doc = (REPO / "docs" / "reliability.md").read_text()
    assert markdown_row(case, message) in doc.splitlines(), (
        f"docs/reliability.md: the row of {case.what!r} is out of date; run "
        ".venv/bin/python tools/make_reliability_table.py"
    )


def test_the_table_covers_every_subcommand():
    commands = {c.argv.split()[0] for c in CASES if c.argv}
    assert commands >= {"render", "detect", "demo", "sim", "calibrate", "process-bag", "stream",
                        "view", "control"}  # fmt: skip
    assert len(CASES) >= 60
    assert len({c.argv for c in CASES}) == len({c.what for c in CASES}) == len(CASES)


def test_the_doc_table_has_one_row_per_case():
    doc = (REPO / "docs" / "reliability.md").read_text()
    assert TABLE_HEAD in doc
    table = doc.partition("<!-- cases -->")[2].partition("<!-- /cases -->")[0]
    rows = [ln for ln in table.splitlines() if ln.startswith("| ") and " | `" in ln]
    assert len(rows) == len(CASES), "run .venv/bin/python tools/make_reliability_table.py"


@pytest.mark.parametrize("case", FAST, ids=[c.what for c in FAST])
def test_case(case, fixtures, tmp_path):
    outcome, message = _run(case, fixtures, tmp_path)
    _check(case, outcome, tmp_path)
    _check_doc_row(case, message)


@pytest.mark.slow
@pytest.mark.parametrize("case", RENDERED, ids=[c.what for c in RENDERED])
def test_case_on_a_rendered_pair(case, rendered_fixtures, tmp_path):
    outcome, message = _run(case, rendered_fixtures, tmp_path)
    _check(case, outcome, tmp_path)
    _check_doc_row(case, message)


def _pipevision() -> list[str]:
    exe = Path(sys.executable).parent / "pipevision"
    return [str(exe)] if exe.exists() else [sys.executable, "-m", "pipevision.cli"]


@pytest.mark.parametrize(
    "argv, code",
    [
        (["detect", "--calib", "{pair}/calib", "{pair}/left.png", "{pair}/right.png",
          "--gravity", "0,0,0"], 2),
        (["stream", "render", "--endpoint", "tcp://127.0.0.1:99999"], 2),
        (["detect", "--calib", "{pair}/nope", "a.png", "b.png"], 3),
        (["stream", "{pair}", "--calib", "{pair}/calib", "--processor",
          "cli_cases:broken_factory"], 70),
        (["stream", "{pair}", "--calib", "{pair}/calib", "--processor",
          "cli_cases:interrupted_in_c_factory"], 130),  # Ctrl-C while numba compiles
        (["stream", "{pair}", "--calib", "{pair}/calib", "--processor",
          "cli_cases:interrupted_in_a_kernel_factory"], 130),  # Ctrl-C as a kernel returns
    ],
)  # fmt: skip
def test_the_installed_command_prints_no_traceback(argv, code, fixtures):
    argv = [a.format(**fixtures) for a in argv]
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(REPO), str(REPO / "tests")])}
    proc = subprocess.run(_pipevision() + argv, capture_output=True, text=True, env=env)
    assert proc.returncode == code, proc.stderr
    assert "Traceback" not in proc.stderr
    assert proc.stderr.strip().splitlines()[-1].startswith("pipevision ")


def test_debug_shows_the_traceback(tmp_path, capsys):
    from pipevision.cli import main

    nope = str(tmp_path / "nope")
    assert main(["render", "--calib", nope, "--out", str(tmp_path / "x"), "--debug"]) == 3
    err = capsys.readouterr().err
    assert "Traceback" in err and "CalibrationError" in err
    assert err.strip().splitlines()[-1].startswith(f"pipevision render: error: {nope}")


def test_demo_exits_1_when_the_trial_fails(monkeypatch, capsys):
    from types import SimpleNamespace

    import pipevision.runs.demo as demo
    from pipevision.cli import main

    calls = {}

    def fake_run_demo(out, condition, seed, scale, perception, record):
        calls["perception"] = perception
        return demo.DemoOutput(SimpleNamespace(success=False), f"perception {perception}: lost")

    monkeypatch.setattr(demo, "run_demo", fake_run_demo)
    assert main(["demo", "--no-record"]) == 1
    assert calls["perception"] == "pipeline"  # the default; no silent fallback to truth
    assert "perception pipeline" in capsys.readouterr().out
    assert not hasattr(demo, "pipeline_available")


def test_make_sample_bag_writes_more_pairs_than_the_renderer_keeps_truths_of(tmp_path, monkeypatch):
    """`tools/make_sample_bag.py --n 65` raised KeyError: RenderSource keeps 64 truths."""
    import json

    import pipevision.sim.render.render_source as sources
    from pipevision.io.bags.writer import truth_path
    from pipevision.sim.render.render_source import make_sample_bag

    original = sources.RenderSource
    monkeypatch.setattr(sources, "RenderSource", lambda **kw: original(keep_truths=1, **kw))
    bag = make_sample_bag(tmp_path / "s.bag", 3, fmt="ros1", scale=0.125)
    lines = truth_path(bag).read_text().splitlines()
    assert [json.loads(ln)["seq"] for ln in lines] == [0, 1, 2]


def _library_calls():
    from pipevision.calibration.corners import Board
    from pipevision.calibration.intrinsics import CalibConfig
    from pipevision.io.stream.endpoints import check_endpoint
    from pipevision.io.stream.poses import PosePublisher
    from pipevision.mission.trial import TrialConfig
    from pipevision.runs.campaign import run_campaign
    from pipevision.runs.stream_run import StreamJob
    from pipevision.sim.render.files import render_seeded
    from pipevision.sim.render.scenario import ScenarioConfig
    from pipevision.vision.pipeline import PipelineConfig
    from pipevision.vision.pose.pipe_frame import PipeFrameConfig

    return [
        ("radius 0", lambda: PipelineConfig(radius_m=0.0), "radius_m"),
        ("radius nan", lambda: PipelineConfig(radius_m=float("nan")), "radius_m"),
        ("radius -0.05", lambda: PipelineConfig(radius_m=-0.05), "radius_m"),
        ("length -1", lambda: PipeFrameConfig(length_m=-1.0), "length_m"),
        ("length 0", lambda: PipeFrameConfig(length_m=0.0), "length_m"),
        ("vision rate 0", lambda: TrialConfig(vision_rate_hz=0.0), "vision_rate_hz"),
        ("subpix -3", lambda: CalibConfig(subpix_window_px=-3), "subpix_window_px"),
        ("campaign n -3", lambda: run_campaign("/nonexistent/never", n=-3), "n >= 1"),
        ("seed -1", lambda: render_seeded(seed=-1), "seed"),
        ("max frames 0", lambda: StreamJob("render", max_frames=0), "max_frames"),
        ("start delay -1", lambda: StreamJob("render", start_delay_s=-1.0), "start_delay_s"),
        ("port 99999", lambda: check_endpoint("tcp://127.0.0.1:99999"), "1-65535"),
        ("publisher port 99999", lambda: PosePublisher("tcp://127.0.0.1:99999"), "1-65535"),
        ("square inf", lambda: Board(9, 6, float("inf")), "finite"),
        ("radius a string", lambda: PipelineConfig(radius_m="0.05"), "must be a number"),  # type: ignore[arg-type]
        ("scenario radius -1", lambda: ScenarioConfig(pipe_radius_m=-1), "pipe_radius_m"),
        ("scenario 1.5 rocks", lambda: ScenarioConfig(rocks=1.5), "whole number"),  # type: ignore[arg-type]
        ("scenario range far-near", lambda: ScenarioConfig(range_m=(3.0, 1.0)), "(near, far)"),
        ("scenario arm unknown", lambda: ScenarioConfig(arm="wave"), "'wave' unknown"),
    ]


LIBRARY_CASES = ["radius 0", "radius nan", "radius -0.05", "length -1", "length 0",
                 "vision rate 0", "subpix -3", "campaign n -3", "seed -1", "max frames 0",
                 "start delay -1", "port 99999", "publisher port 99999", "square inf",
                 "radius a string", "scenario radius -1", "scenario 1.5 rocks",
                 "scenario range far-near", "scenario arm unknown"]  # fmt: skip


def test_the_library_cases_are_all_listed():
    assert [what for what, _, _ in _library_calls()] == LIBRARY_CASES


@pytest.mark.parametrize("what", LIBRARY_CASES)
def test_library_entry_points_refuse_the_same_values(what):
    """Python users get the same answer as the command line: a PipevisionError naming it."""
    from pipevision.errors import PipevisionError

    _, call, words = next(c for c in _library_calls() if c[0] == what)
    with pytest.raises(PipevisionError, match=words.replace("+", r"\+")):
        call()


def test_a_second_publisher_on_a_live_ipc_path_fails_and_a_stale_one_is_reused(tmp_path):
    import socket

    from pipevision.errors import OutputError
    from pipevision.io.stream.poses import PosePublisher

    endpoint = f"ipc://{tmp_path}/p.ipc"
    with PosePublisher(endpoint):
        with pytest.raises(OutputError, match=r"p\.ipc: another process is publishing"):
            PosePublisher(endpoint)
    stale = tmp_path / "stale.ipc"  # a socket file nobody listens on (a crashed publisher)
    s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    s.bind(str(stale))
    s.close()
    assert stale.exists()
    with PosePublisher(f"ipc://{stale}") as pub:
        assert pub.endpoint.endswith("stale.ipc")
