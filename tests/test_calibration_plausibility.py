"""Calibrations without physical sense are refused, with the likely cause, and nothing written.

Units a user gets wrong (a square in millimetres, poses in millimetres read as metres), a fit
worse than no model and NaN: exit 1 (`ImplausibleCalibration`), no output folder, unless
--accept-implausible (written, the doubts in the summary and in report.json; NaN never).
"""

from __future__ import annotations

import json
import math
import re
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import test_calibration_cli
from conftest import SHARED_DATA, needs_shared

from pipevision.calibration.board_images import SyntheticSetConfig, write_board_stereo_set
from pipevision.calibration.plausibility import (
    MAX_PORT_DISTANCE_M,
    flat_port_doubts,
    refuse_implausible,
)
from pipevision.cli import main
from pipevision.errors import EXIT_FAILED_RUN, CalibrationError, ImplausibleCalibration
from pipevision.json_types import plain_json

TABB = SHARED_DATA / "handeye_tabb1"
CFG = SyntheticSetConfig(cols=7, rows=5, square_m=0.03, range_m=(0.3, 0.45), max_tilt_deg=45)


@pytest.fixture(scope="module")
def stereo_set(tmp_path_factory):
    """The rendered board set of test_calibration_cli (a 0.1 m rig), its folder."""
    return test_calibration_cli.stereo_set.__wrapped__(tmp_path_factory)[1]


def _stereo(folder: Path, out: Path, square: str, *extra: str) -> list[str]:
    return ["calibrate", "stereo", "--left", str(folder / "left_*.png"),
            "--right", str(folder / "right_*.png"), "--pattern", "7x5", "--square", square,
            "--out", str(out), "--no-progress", *extra]  # fmt: skip


def test_square_in_millimetres_is_refused_with_the_cause(stereo_set, tmp_path, capsys):
    out = tmp_path / "mm"
    assert main(_stereo(stereo_set, out, "30")) == EXIT_FAILED_RUN
    err = capsys.readouterr().err
    assert (
        re.search(r"baseline (99\.[5-9]|100\.[0-4])\d* m", err)
        and "is --square in metres (0.04 for 40 mm squares)?" in err
    )
    assert "--accept-implausible" in err
    assert not out.exists()


def test_insisting_writes_it_with_the_doubts(stereo_set, tmp_path, capsys):
    out = tmp_path / "mm"
    assert main(_stereo(stereo_set, out, "30", "--accept-implausible")) == 0
    text = capsys.readouterr().out
    assert re.search(r"WARNING \(accepted\): baseline (99\.[5-9]|100\.[0-4])", text)
    doc = json.loads((out / "report.json").read_text())
    assert len(doc["implausible"]) == 1 and "is --square in metres" in doc["implausible"][0]
    assert (out / "left.yaml").is_file()


def test_a_plausible_calibration_records_no_doubts(stereo_set, tmp_path, capsys):
    out = tmp_path / "ok"
    assert main(_stereo(stereo_set, out, "0.03")) == 0
    assert "WARNING" not in capsys.readouterr().out
    assert json.loads((out / "report.json").read_text())["implausible"] == []


@needs_shared(TABB)
def test_hand_eye_poses_in_the_wrong_unit_are_refused(tmp_path, capsys):
    """The TABB poses are in millimetres: read as metres, the arm is 1000x too large."""
    out = tmp_path / "tabb"
    code = main(["calibrate", "system", "--images", str(TABB / "image*.png"),
                 "--poses", str(TABB / "robot_cali.txt"), "--poses-convention", "T_gripper_base",
                 "--poses-unit", "m", "--arrangement", "eye-in-hand", "--pattern", "8x6",
                 "--square", "0.0285", "--out", str(out), "--no-progress"])  # fmt: skip
    assert code == EXIT_FAILED_RUN
    err = capsys.readouterr().err
    assert "is beyond centimetres" in err and "is --poses-unit right" in err
    assert "radians" in err
    assert not out.exists()


def _flat(rms: float, d0: float, lens_estimated: bool = False) -> SimpleNamespace:
    cam = SimpleNamespace(port=SimpleNamespace(d0_m=d0))
    housing = SimpleNamespace(left=cam, right=cam, T_right_left=np.eye(4))
    return SimpleNamespace(rms_px=rms, housing=housing, lens_estimated=lens_estimated)


def test_flat_port_fits_worse_than_no_ports_or_ports_far_away_are_doubted():
    cal = SimpleNamespace(rms_px=0.196)
    assert flat_port_doubts(_flat(0.15, 0.03), cal) == []  # type: ignore[arg-type]
    assert flat_port_doubts(_flat(0.21, 0.03), cal) == []  # as good, within the fits' noise
    (worse,) = flat_port_doubts(_flat(2.312, 0.03), cal)  # type: ignore[arg-type]
    assert "2.312 px against 0.196 px" in worse and "--air-calib" in worse
    far = flat_port_doubts(_flat(0.15, 7.09), cal)  # type: ignore[arg-type]
    assert len(far) == 2 and all("7090 mm is outside 0-100 mm" in d for d in far)
    assert len(flat_port_doubts(_flat(0.15, -0.001), cal)) == 2  # type: ignore[arg-type]
    assert flat_port_doubts(_flat(0.15, MAX_PORT_DISTANCE_M), cal) == []  # type: ignore[arg-type]
    (nan,) = flat_port_doubts(_flat(math.nan, 0.03), cal)  # type: ignore[arg-type]
    assert "NaN or inf" in nan


def test_nan_is_refused_even_when_the_user_insists():
    assert refuse_implausible([], accept=False, what="x") == []
    assert refuse_implausible(["far"], accept=True, what="x") == ["far"]
    with pytest.raises(ImplausibleCalibration, match="x makes no physical sense: far"):
        refuse_implausible(["far"], accept=False, what="x")
    with pytest.raises(ImplausibleCalibration, match=r"\(nothing was written\)"):
        refuse_implausible(["the result holds NaN or inf: the solver diverged"], True, "x")
    assert issubclass(ImplausibleCalibration, CalibrationError)
    assert ImplausibleCalibration.exit_code == EXIT_FAILED_RUN


def test_report_json_holds_null_where_a_figure_is_nan():
    doc = {"std_t_m": [math.nan, 1.0], "a": {"b": math.inf}, "n": 3, "s": "x"}
    assert plain_json(doc) == {"std_t_m": [None, 1.0], "a": {"b": None}, "n": 3, "s": "x"}
    json.dumps(plain_json(doc), allow_nan=False)


def test_n_water_fit_needs_lenses_from_air(stereo_set, tmp_path, capsys):
    args = _stereo(stereo_set, tmp_path / "w", "0.03", "--housing", "flat", "--n-water", "fit")
    assert main(args) == 2
    assert "--n-water fit: needs the lenses from air (--air-calib DIR)" in capsys.readouterr().err
    assert main([*args[:-1], "fat"]) == 2
    assert "--n-water: expected a finite number > 0 or 'fit', got 'fat'" in capsys.readouterr().err


@pytest.fixture(scope="module")
def port_water_set(tmp_path_factory):
    """8 in-water board pairs drawn through calib/sim_port's true ports (at 1292x964)."""
    from conftest import REPO

    from pipevision.calib_files.housing import load_housing
    from pipevision.calibration.port_views import port_board_views

    cfg = SyntheticSetConfig(range_m=(0.6, 1.2), margin=0.03)
    truth = load_housing(REPO / "calib" / "sim_port")
    rng = np.random.default_rng(5)
    folder = tmp_path_factory.mktemp("port_water")
    write_board_stereo_set(truth, port_board_views(truth, cfg, 8, rng), cfg, folder, rng, 1)
    return folder, cfg, REPO / "calib" / "sim"


def test_flat_port_fit_with_another_rigs_air_calib_is_refused(port_water_set, tmp_path, capsys):
    """The issue's case: --air-calib of another rig (calib/sim) gave a poor fit, exit 0 and a
    housing.yaml that detect then used. Now: exit 1, the figures and the likely cause, nothing
    written; --accept-implausible writes it, with the doubts and the fit's 'poor' verdict."""
    folder, cfg, other_rig = port_water_set
    out = tmp_path / "port"
    args = ["calibrate", "stereo", "--left", str(folder / "left_*.png"),
            "--right", str(folder / "right_*.png"), "--pattern", f"{cfg.cols}x{cfg.rows}",
            "--square", str(cfg.square_m), "--out", str(out), "--no-progress",
            "--housing", "flat", "--air-calib", str(other_rig)]  # fmt: skip
    assert main(args) == EXIT_FAILED_RUN
    err = capsys.readouterr().err
    assert re.search(r"fits worse than the in-water pinhole \(refracted RMS [\d.]+ px against", err)
    assert re.search(r"port distance -?[\d.]+ mm is outside 0-100 mm", err)
    assert "are the in-air images (--air-calib) of this rig, with the same lenses" in err
    assert "nothing was written; --accept-implausible writes it anyway" in err
    assert not out.exists()
    assert main([*args, "--accept-implausible"]) == 0
    text = capsys.readouterr().out
    assert re.search(r"flat ports \(lenses from air\): refracted RMS [\d.]+ px \(poor;", text)
    assert text.count("WARNING (accepted):") >= 2
    doc = json.loads((out / "report.json").read_text())
    assert doc["flat_port"]["verdict"] == "poor" and len(doc["implausible"]) >= 2
    assert (out / "housing.yaml").is_file()


def test_swapped_left_and_right_images_are_refused(stereo_set, tmp_path, capsys):
    """#145: --left and --right globs swapped put the right camera 0.1 m to the left."""
    out = tmp_path / "swapped"
    args = ["calibrate", "stereo", "--left", str(stereo_set / "right_*.png"),
            "--right", str(stereo_set / "left_*.png"), "--pattern", "7x5", "--square", "0.03",
            "--out", str(out), "--no-progress"]  # fmt: skip
    assert main(args) == EXIT_FAILED_RUN
    err = capsys.readouterr().err
    assert re.search(r"the right camera is 0\.(099|100)\d* m to the left", err), err
    assert "are --left and --right swapped?" in err and not out.exists()
