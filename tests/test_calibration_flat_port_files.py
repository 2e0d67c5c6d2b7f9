"""`run_stereo(..., housing="flat")`: in-water board images through ports to housing.yaml."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import REPO

from pipevision.calib_files import load_stereo, save_stereo
from pipevision.calib_files.housing import load_housing
from pipevision.calibration.board_images import SyntheticSetConfig, write_board_stereo_set
from pipevision.calibration.corners import Board
from pipevision.calibration.port_views import port_board_views
from pipevision.calibration.workflow import run_stereo
from pipevision.errors import CalibrationError

CFG = SyntheticSetConfig(range_m=(0.7, 1.8), margin=0.03)


@pytest.fixture(scope="module")
def port_set(tmp_path_factory):
    """10 in-water views through the ports of calib/sim_port at 646x482, and the air calib."""
    truth = load_housing(REPO / "calib" / "sim_port").scaled(0.5)
    folder = tmp_path_factory.mktemp("port_set")
    rng = np.random.default_rng(4)
    Ts = port_board_views(truth, CFG, 10, rng)
    write_board_stereo_set(truth, Ts, CFG, folder / "water", rng)
    save_stereo(truth.lens_rig(), folder / "air")
    return truth, folder


@pytest.mark.slow
def test_flat_port_run_writes_housing_and_pinhole(port_set):
    truth, folder = port_set
    out = folder / "calib"
    cal, summary = run_stereo(
        str(folder / "water" / "left_*.png"), str(folder / "water" / "right_*.png"),
        Board(CFG.cols, CFG.rows, CFG.square_m), out, progress=False, housing="flat",
        air_calib=folder / "air",
    )  # fmt: skip
    est = load_housing(out)
    doc = json.loads((out / "report.json").read_text())
    fp = doc["flat_port"]
    # 10 views at half resolution: d0 is the weakest parameter (tools/bench_refraction.py
    # measures the full-resolution figures); within 3 of its reported sigmas
    for side, e, t in (("left", est.left, truth.left), ("right", est.right, truth.right)):
        sigma = fp[side]["d0_sigma_m"]
        assert 1e-4 < sigma < 0.004
        assert abs(e.port.d0_m - t.port.d0_m) < 3 * sigma + 5e-4
        assert np.degrees(np.arccos(min(1.0, e.port.normal @ t.port.normal))) < 0.5
        assert e.lens == t.lens  # the in-air lenses are kept
    approx = load_stereo(out)  # left.yaml/right.yaml: the in-water pinhole approximation
    assert approx.left.fx > 1.3 * truth.left.lens.fx
    assert fp["lens_source"] == "in-air calibration" and fp["rms_px"] < 0.3
    assert {"housing.yaml", "per_view_error_flat_port.png"} <= set(doc["files"])
    assert "flat ports (lenses from air)" in summary and "left port: d0" in summary


@pytest.mark.slow
def test_flat_port_run_without_air_warns(port_set, tmp_path):
    _, folder = port_set
    _, summary = run_stereo(
        str(folder / "water" / "left_*.png"), str(folder / "water" / "right_*.png"),
        Board(CFG.cols, CFG.rows, CFG.square_m), tmp_path / "c", progress=False,
        housing="flat",
    )  # fmt: skip
    assert "WARNING: no in-air lens calibration" in summary
    doc = json.loads((tmp_path / "c" / "report.json").read_text())
    assert doc["flat_port"]["lens_source"] == "estimated in water"


def test_unknown_housing_is_refused(tmp_path):
    with pytest.raises(CalibrationError, match="housing must be 'flat'"):
        run_stereo(str(tmp_path / "l*.png"), str(tmp_path / "r*.png"), Board(9, 6, 0.04),
                   tmp_path / "c", housing="dome")  # fmt: skip
