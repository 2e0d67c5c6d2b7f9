"""`detect --save-overlay` (runs/overlay.py): what the pipeline saw, on both images."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from pipevision.cli import main
from pipevision.runs.overlay import AXIS_BGR, LINE_BGR, ROI_BGR


@pytest.fixture(scope="module")
def pair(tmp_path_factory):
    from pipevision.calib_files import load_stereo, save_stereo
    from pipevision.package_data import SIM_CALIB
    from pipevision.sim.render.files import render_to_folder

    root = tmp_path_factory.mktemp("overlay")
    save_stereo(load_stereo(SIM_CALIB).scaled(0.25), root / "calib")
    render_to_folder(root / "pair", seed=0, calib=root / "calib")
    return root / "pair"


def _count(img: np.ndarray, bgr: tuple[int, int, int]) -> int:
    return int(np.all(img == np.asarray(bgr, np.uint8), axis=2).sum())


def test_a_found_pipe_shows_its_lines_axis_and_roi(pair, tmp_path, capsys):
    out = tmp_path / "sub" / "overlay.png"
    argv = ["detect", "--calib", str(pair / "calib"), str(pair / "left.png")]
    assert main([*argv, str(pair / "right.png"), "--save-overlay", str(out)]) == 0
    img = cv2.imread(str(out))
    h, w = cv2.imread(str(pair / "left.png")).shape[:2]
    assert img.shape == (h, 2 * w, 3)
    for half in (img[:, :w], img[:, w:]):
        assert _count(half, LINE_BGR) > 20 and _count(half, AXIS_BGR) > 10
    # the ROI tint: inside the pipe's mask the green channel is raised towards ROI_BGR
    mask = cv2.imread(str(pair / "left_pipe_mask.png"), cv2.IMREAD_GRAYSCALE) > 0
    raw = cv2.imread(str(pair / "left.png"))
    assert img[:, :w][mask][:, 1].mean() > raw[mask][:, 1].mean() * 0.6 + ROI_BGR[1] * 0.4 - 15
    assert "overlay:" in capsys.readouterr().err


def test_no_detection_names_the_settings_and_the_overlay_says_why(pair, tmp_path, capsys):
    for side, level in (("left", 90), ("right", 91)):
        blank = np.full_like(cv2.imread(str(pair / f"{side}.png")), level)
        cv2.imwrite(str(tmp_path / f"{side}.png"), blank)
    out = tmp_path / "none.png"
    argv = ["detect", "--calib", str(pair / "calib"), str(tmp_path / "left.png")]
    assert main([*argv, str(tmp_path / "right.png"), "--save-overlay", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "no pipe" in printed and "settings that decide it: detect2d.roi.*" in printed
    assert out.is_file() and _count(cv2.imread(str(out)), AXIS_BGR) == 0


def test_an_overlay_that_is_no_image_file_is_refused(pair, capsys):
    argv = ["detect", "--calib", str(pair / "calib"), str(pair / "left.png")]
    assert main([*argv, str(pair / "right.png"), "--save-overlay", "x.txt"]) == 2
    assert "FILE.png or FILE.jpg" in capsys.readouterr().err
