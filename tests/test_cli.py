"""The `pipevision` command line: help, render, errors."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from pipevision.calib_files import load_stereo
from pipevision.cli import build_parser, main


def test_help_lists_the_subcommands(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    for command in ("render", "demo"):
        assert command in out


def test_no_command_prints_help_and_fails(capsys):
    assert main([]) == 2
    assert "usage: pipevision" in capsys.readouterr().out


def test_render_writes_images_truth_and_calibration(tmp_path, capsys):
    out = tmp_path / "pair"
    assert (
        main(["render", "--condition", "night", "--seed", "2", "--binning", "2", "--out", str(out)])
        == 0
    )
    left, right = cv2.imread(str(out / "left.png")), cv2.imread(str(out / "right.png"))
    assert left.shape == right.shape == (482, 646, 3)
    truth = json.loads((out / "truth.json").read_text())
    assert truth["condition"] == "night"
    T = np.array(truth["pipes"][0]["T_cam_pipe"])
    assert T.shape == (4, 4) and np.allclose(T[:3, :3].T @ T[:3, :3], np.eye(3))
    rig = load_stereo(out / "calib")
    assert (rig.left.width, rig.left.height) == (646, 482)
    mask = cv2.imread(str(out / "left_pipe_mask.png"), cv2.IMREAD_GRAYSCALE)
    assert (mask > 0).sum() == truth["pipes"][0]["pixels_left"] > 1000


def test_render_rejects_an_unknown_condition(tmp_path, capsys):
    assert main(["render", "--condition", "murky", "--out", str(tmp_path / "x")]) == 1
    err = capsys.readouterr().err
    assert "unknown condition 'murky'" in err and "clear" in err


def test_parser_knows_every_documented_subcommand():
    sub = next(a for a in build_parser()._actions if a.dest == "command")
    assert {"render", "demo"} <= set(sub.choices)
