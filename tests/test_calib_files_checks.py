"""What load_stereo and save_stereo refuse: rigs no stereo camera has, paths that are none.

A right camera left of the left one (the files or the calibration globs swapped, #27, #145), a
baseline of hundreds of metres (Tx in millimetres, #19), an empty path (#201), writing into an
existing file, /proc or from a non-rig (#205-#207).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml
from test_calib_files import SIM, random_rig

from pipevision.calib_files import load_stereo, save_stereo
from pipevision.errors import ArgumentError, CalibrationError, OutputError
from pipevision.stereo import StereoRig, swapped_cameras
from pipevision.transforms import make_T


def _scaled_tx(folder: Path, factor: float) -> None:
    path = folder / "right.yaml"
    doc = yaml.safe_load(path.read_text())
    doc["projection_matrix"]["data"][3] *= factor
    path.write_text(yaml.safe_dump(doc))


def _copy_sim(tmp_path: Path) -> Path:
    out = tmp_path / "c"
    out.mkdir()
    for name in ("left.yaml", "right.yaml"):
        (out / name).write_text((SIM / name).read_text())
    return out


def test_the_project_calibrations_load() -> None:
    for folder in (SIM, SIM.parent / "sim_port", SIM.parent / "sim_port" / "air"):
        rig = load_stereo(folder)
        assert swapped_cameras(rig) == 0.0 and 0.2 < rig.baseline < 0.4


def test_a_right_camera_on_the_left_is_refused(tmp_path: Path) -> None:
    c = _copy_sim(tmp_path)
    _scaled_tx(c, -1.0)  # Tx = +fx' * b: the right camera 0.28 m to the left
    with pytest.raises(CalibrationError, match=r"0\.28 m to the left of the left camera.*swapped"):
        load_stereo(c)


def test_a_baseline_in_millimetres_is_refused(tmp_path: Path) -> None:
    c = _copy_sim(tmp_path)
    _scaled_tx(c, 1000.0)
    with pytest.raises(CalibrationError, match=r"baseline 280 m is beyond.*in millimetres"):
        load_stereo(c)


def test_swapped_cameras_judges_horizontal_rigs_only() -> None:
    rig = random_rig("plumb_bob", 0)
    R = rig.T_right_left[:3, :3]
    for c, left_by in (((-0.3, 0.01, 0), 0.3), ((0.3, 0.01, 0), 0.0), ((-0.01, 0.3, 0), 0.0)):
        moved = StereoRig(rig.left, rig.right, make_T(R, -R @ np.array(c, float)))
        assert swapped_cameras(moved) == pytest.approx(left_by)


@pytest.mark.parametrize("path", ["", "  "])
def test_an_empty_path_is_refused(path: str) -> None:
    with pytest.raises(CalibrationError, match="is an empty path: pass the folder"):
        load_stereo(path)
    with pytest.raises(ArgumentError, match="got NoneType"):
        load_stereo(None)  # type: ignore[arg-type]


def test_save_stereo_refuses_what_it_cannot_write(tmp_path: Path) -> None:
    rig = random_rig("plumb_bob", 1)
    (tmp_path / "file.json").write_text("{}")
    with pytest.raises(OutputError, match="is an existing file: pass a folder"):
        save_stereo(rig, tmp_path / "file.json")
    with pytest.raises(OutputError, match="kernel file system"):
        save_stereo(rig, "/proc/x")
    with pytest.raises(ArgumentError, match="takes a StereoRig .*got str"):
        save_stereo("rig", tmp_path / "r")  # type: ignore[arg-type]
    with pytest.raises(OutputError, match="cannot write the calibration"):
        save_stereo(rig, tmp_path / "file.json" / "sub")
    save_stereo(rig, tmp_path / "ok")
    assert load_stereo(tmp_path / "ok") == load_stereo(tmp_path / "ok")
