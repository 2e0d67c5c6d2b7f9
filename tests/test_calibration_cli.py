"""`pipevision calibrate stereo|system`: exit codes, summaries, errors that name the files."""

from __future__ import annotations

import json
import re
from pathlib import Path

import cv2
import numpy as np
import pytest
from conftest import SHARED_DATA, needs_shared

from pipevision.calib_files import load_stereo
from pipevision.calibration.board_images import (
    SyntheticSetConfig,
    board_views,
    write_board_stereo_set,
)
from pipevision.camera import CameraModel
from pipevision.cli import main
from pipevision.stereo import StereoRig
from pipevision.transforms import make_T

DATA = SHARED_DATA
TABB = DATA / "handeye_tabb1"
CFG = SyntheticSetConfig(cols=7, rows=5, square_m=0.03, range_m=(0.3, 0.45), max_tilt_deg=45)


@pytest.fixture(scope="module")
def stereo_set(tmp_path_factory):
    K = np.array([[300.0, 0, 160], [0, 300, 120], [0, 0, 1]])
    cam = CameraModel(320, 240, K, [-0.1, 0.02, 0, 0, 0], "plumb_bob", "c")
    rig = StereoRig(cam, cam, make_T(np.eye(3), [-0.1, 0, 0]))
    rng = np.random.default_rng(11)
    folder = tmp_path_factory.mktemp("cli_set")
    write_board_stereo_set(rig, board_views(rig, CFG, 8, rng), CFG, folder, rng)
    return rig, folder


def _stereo_args(folder: Path, out: Path, right: str = "right_*.png") -> list[str]:
    return ["calibrate", "stereo", "--left", str(folder / "left_*.png"),
            "--right", str(folder / right), "--pattern", "7x5", "--square", "0.03",
            "--out", str(out), "--no-progress"]  # fmt: skip


def test_calibrate_stereo_prints_a_summary_and_writes_the_folder(stereo_set, tmp_path, capsys):
    rig, folder = stereo_set
    assert main(_stereo_args(folder, tmp_path / "out")) == 0
    text = capsys.readouterr().out
    assert "8 of 8 pairs used" in text and re.search(r"baseline 0\.(099|100)\d m", text)
    assert load_stereo(tmp_path / "out").baseline == pytest.approx(0.1, abs=0.002)


def test_unreadable_image_is_named_and_nothing_is_written(stereo_set, tmp_path, capsys):
    _, folder = stereo_set
    bad = tmp_path / "imgs"
    bad.mkdir()
    for p in folder.glob("*.png"):
        (bad / p.name).write_bytes(p.read_bytes())
    (bad / "right_03.png").write_bytes(b"\x89PNG truncated")
    assert main(_stereo_args(bad, tmp_path / "out")) == 3  # ImageError: unusable input
    err = capsys.readouterr().err
    assert "pipevision calibrate stereo: error:" in err and "right_03.png" in err
    assert not (tmp_path / "out").exists()
    assert not [p for p in tmp_path.iterdir() if "staging" in p.name]


def test_left_right_count_mismatch_is_an_error(stereo_set, tmp_path, capsys):
    _, folder = stereo_set
    assert main(_stereo_args(folder, tmp_path / "out", right="right_0[0-5].png")) == 3
    err = capsys.readouterr().err
    assert "8 left and 6 right images" in err and "left_06.png" in err
    assert not (tmp_path / "out").exists()


def test_wrong_pattern_is_an_error(stereo_set, tmp_path, capsys):
    _, folder = stereo_set
    args = _stereo_args(folder, tmp_path / "out")
    args[args.index("7x5")] = "9x7"
    assert main(args) == 3
    assert "9x7 inner-corner board was not found in any of 8 pairs" in capsys.readouterr().err


def test_calibrate_without_a_subcommand_prints_help(capsys):
    assert main(["calibrate"]) == 2
    assert "stereo" in capsys.readouterr().out


@needs_shared(TABB)
def test_calibrate_system_on_the_tabb_data(tmp_path, capsys):
    out = tmp_path / "tabb"
    code = main(["calibrate", "system", "--images", str(TABB / "image*.png"),
                 "--poses", str(TABB / "robot_cali.txt"), "--poses-convention", "T_gripper_base",
                 "--poses-unit", "mm", "--arrangement", "eye-in-hand", "--pattern", "8x6",
                 "--square", "0.0285", "--out", str(out), "--no-progress"])  # fmt: skip
    assert code == 0
    text = capsys.readouterr().out
    assert "30 of 30 images used" in text
    doc = json.loads((out / "report.json").read_text())
    assert doc["board_error_m"]["median"] < 0.010 and "T_link_cam" in doc
    assert not (out / "system_extrinsics.yaml").exists()  # eye-in-hand: no vehicle extrinsics
    assert cv2.imread(str(out / "board_error.png")) is not None
