"""`pipevision render`'s world flags: pipe colour and finish, floor, clutter, no pipe."""

from __future__ import annotations

import json

import cv2
import numpy as np

from pipevision.calib_files import load_stereo, save_stereo
from pipevision.cli import render as render_cli
from pipevision.cli.main import main
from pipevision.sim.render.files import DEFAULT_CALIB
from pipevision.sim.render.materials import PIPE_COLOURS, PIPE_MATERIALS
from pipevision.sim.render.scene import FLOOR_KINDS


def test_the_flags_know_the_renderers_names():
    assert render_cli.PIPE_COLOURS == tuple(PIPE_COLOURS)
    assert render_cli.PIPE_MATERIALS == tuple(PIPE_MATERIALS)
    assert render_cli.FLOOR_KINDS == FLOOR_KINDS


def _render(tmp_path, *flags: str):
    calib = tmp_path / "calib"
    if not calib.exists():
        save_stereo(load_stereo(DEFAULT_CALIB).scaled(0.25), calib)
    out = tmp_path / "_".join(f.strip("-") for f in flags)
    assert main(["render", "--calib", str(calib), "--seed", "3", *flags, "--out", str(out)]) == 0
    return out


def test_a_black_glossy_pipe_on_ripples(tmp_path):
    out = _render(
        tmp_path, "--pipe-colour", "black", "--pipe-material", "gloss", "--floor", "ripples"
    )
    yellow = _render(tmp_path, "--floor", "ripples")
    mask = cv2.imread(str(out / "left_pipe_mask.png"), cv2.IMREAD_GRAYSCALE) > 0
    dark, bright = cv2.imread(str(out / "left.png")), cv2.imread(str(yellow / "left.png"))
    assert mask.sum() > 100
    assert dark[mask].mean() < 0.6 * bright[mask].mean()  # the pipe, not the floor, changed
    assert np.abs(dark[~mask].astype(int) - bright[~mask]).mean() < 3


def test_no_pipe_with_clutter(tmp_path, capsys):
    out = _render(tmp_path, "--no-pipe", "--rocks", "2", "--cables", "2", "--parts", "1")
    assert capsys.readouterr().out.strip() == str(out)
    truth = json.loads((out / "truth.json").read_text())
    assert truth["pipes"] == []
    assert not cv2.imread(str(out / "left_pipe_mask.png"), cv2.IMREAD_GRAYSCALE).any()


def test_a_negative_count_is_refused(tmp_path, capsys):
    assert main(["render", "--rocks", "-1", "--out", str(tmp_path / "x")]) == 2
    assert not (tmp_path / "x").exists()
    assert "--rocks: expected a whole number >= 0, got '-1'" in capsys.readouterr().err
