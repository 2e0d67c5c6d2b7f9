"""Rerun logging: a saved recording passes `rerun rrd verify` and holds the blueprint's entities."""

from __future__ import annotations

import subprocess

import numpy as np
import pytest

from pipevision.errors import PipevisionError
from pipevision.io.rerun_log import (
    RerunLogger,
    _quat_z_to,
    line_points,
    rerun_executable,
    verify_recording,
)


@pytest.fixture(scope="module")
def render():
    from pipevision.io.sources import RenderSource

    src = RenderSource(n=3, seed=5, arm="reach")
    return src, list(src)


def _truth_result(truth) -> dict:
    p = truth.pipes[0]
    return {
        "detected": True,
        "axis_point": p.axis_point,
        "axis_dir": p.axis_dir,
        "end_point": p.end_points[0],
        "T_cam_pipe": p.T_cam_pipe,
        "radius": p.radius,
        "diagnostics": {"failed_stage": None},
    }


def test_saved_recording_verifies_and_has_the_entities(tmp_path, render):
    src, frames = render
    path = tmp_path / "rec.rrd"
    log = RerunLogger(path, rig=src.rig)
    for i, f in enumerate(frames):
        truth = src.truths[f.stamp_ns]
        result = (
            _truth_result(truth)
            if i != 1
            else {
                "detected": True,
                "T_cam_pipe": None,
                "axis_point": [0, 0, 2],
                "axis_dir": [1, 0, 0],
            }
        )
        masks = {
            "left/roi": truth.left.pipe_mask(0),
            "left/arm": truth.left.arm_mask,
            "right/roi": truth.right.pipe_mask(0),
        }
        lines = {
            "left/fitted": [[0.0, 1.0, -120.0], [0.0, 1.0, -140.0]],
            "right/tracked": [[1.0, 0.0, -100.0]],
        }
        log.log_frame(f, result, truth=truth, masks=masks, lines=lines)
    log.close()
    ok, text = verify_recording(path)
    assert ok, text
    printed = subprocess.run(
        [rerun_executable(), "rrd", "print", str(path)], capture_output=True, text=True, timeout=60
    ).stdout
    for entity in (
        "/world/left/image",
        "/world/right/image",
        "/world/left/masks",
        "/world/left/lines/fitted",
        "/world/right/lines/tracked",
        "/world/pipe/estimated",
        "/world/pipe/axis",
        "/world/pipe/truth/0",
        "/world/arm",
        "/pose/x",
        "/pose/truth/z",
        "/world/right",
    ):
        assert f"{entity} " in printed, entity
    assert "Pinhole" in printed and "Blueprint" in printed


def test_line_points_lie_on_the_undistorted_line(sim_rig):
    cam = sim_rig.left
    rng = np.random.default_rng(2)
    for _ in range(10):
        theta = rng.uniform(0, np.pi)
        a, b = np.cos(theta), np.sin(theta)
        u0, v0 = rng.uniform(200, 1000), rng.uniform(200, 700)
        line = np.array([a, b, -(a * u0 + b * v0)])
        uv_d = line_points(line, cam)
        assert uv_d is not None and uv_d.shape == (24, 2)
        xy = cam.normalize(uv_d)  # back to undistorted normalised coordinates
        uv = xy * [cam.fx, cam.fy] + [cam.cx, cam.cy]
        assert np.abs(uv @ line[:2] + line[2]).max() < 1e-3  # px
    assert line_points([0.0, 1.0, 5000.0], cam) is None  # outside the image


def test_quat_takes_z_onto_the_direction():
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(0)
    for d in [*rng.normal(size=(10, 3)), np.array([0, 0, -1.0]), np.array([0, 0, 1.0])]:
        d = d / np.linalg.norm(d)
        R = Rotation.from_quat(_quat_z_to(d)).as_matrix()
        np.testing.assert_allclose(R @ [0, 0, 1], d, atol=1e-12)


def test_bad_target_and_missing_file(tmp_path):
    with pytest.raises(PipevisionError, match="expected a FILE.rrd, 'web'"):
        RerunLogger(tmp_path / "x.txt")
    with pytest.raises(PipevisionError, match="recording not found"):
        verify_recording(tmp_path / "none.rrd")


def test_cli_view_verify(tmp_path, render, capsys):
    from pipevision.cli import main

    src, frames = render
    path = tmp_path / "v.rrd"
    log = RerunLogger(path, rig=src.rig)
    log.log_frame(frames[0], None)
    log.close()
    assert main(["view", str(path), "--verify"]) == 0
    assert "verified without error" in capsys.readouterr().out
    data = path.read_bytes()
    for cut in (len(data) // 2, 100):  # no footer; nothing at all
        path.write_bytes(data[:cut])
        assert main(["view", str(path), "--verify"]) == 1
