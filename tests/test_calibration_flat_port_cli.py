"""`pipevision calibrate stereo --housing flat --air-calib calib/sim_port/air` end to end.

The in-water board set is drawn through the true ports of calib/sim_port (`BoardImager`'s exact
water rays). It is at the full 1292x964 because the in-air calibration it is paired with is
(the CLI refuses lenses calibrated at another resolution); 12 views and one ray per pixel keep
it small. The ports must come back within the issue's tolerances: d0 within 2 mm, the normal
within 0.5 deg.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import REPO

from pipevision.calib_files import load_stereo
from pipevision.calib_files.housing import load_housing
from pipevision.calibration.board_images import SyntheticSetConfig, write_board_stereo_set
from pipevision.calibration.port_views import port_board_views
from pipevision.cli import main

PORT = REPO / "calib" / "sim_port"
CFG = SyntheticSetConfig(range_m=(0.6, 1.2), margin=0.03)


@pytest.mark.slow
def test_cli_flat_port_with_air_calib_recovers_the_ports(tmp_path, capsys):
    truth = load_housing(PORT)
    rng = np.random.default_rng(5)
    Ts = port_board_views(truth, CFG, 12, rng)
    write_board_stereo_set(truth, Ts, CFG, tmp_path / "water", rng, supersample=1)
    out = tmp_path / "calib"
    code = main(["calibrate", "stereo",
                 "--left", str(tmp_path / "water" / "left_*.png"),
                 "--right", str(tmp_path / "water" / "right_*.png"),
                 "--pattern", f"{CFG.cols}x{CFG.rows}", "--square", str(CFG.square_m),
                 "--out", str(out), "--no-progress",
                 "--housing", "flat", "--air-calib", str(PORT / "air")])  # fmt: skip
    text = capsys.readouterr().out
    assert code == 0
    assert "flat ports (lenses from air)" in text
    assert (out / "housing.yaml").is_file()
    est = load_housing(out)
    for e, t in ((est.left, truth.left), (est.right, truth.right)):
        assert e.lens == t.lens  # the in-air lenses are kept as given
        assert abs(e.port.d0_m - t.port.d0_m) < 0.002
        assert np.degrees(np.arccos(min(1.0, e.port.normal @ t.port.normal))) < 0.5
        assert e.port.thickness_m == 0.01 and e.port.n_glass == 1.49 and e.port.n_water == 1.335
    dT = np.linalg.inv(est.T_right_left) @ truth.T_right_left
    assert np.linalg.norm(dT[:3, 3]) < 0.002
    doc = json.loads((out / "report.json").read_text())
    assert doc["flat_port"]["lens_source"] == "in-air calibration"
    assert "housing.yaml" in doc["files"]
    # left.yaml/right.yaml: the in-water pinhole approximation, magnified by about n_water
    assert load_stereo(out).left.fx > 1.25 * truth.left.lens.fx
