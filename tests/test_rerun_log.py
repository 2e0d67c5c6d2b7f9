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


def _printed(path) -> str:
    """What `rerun rrd print` says of a recording (its entities, among others)."""
    return subprocess.run(
        [rerun_executable(), "rrd", "print", str(path)], capture_output=True, text=True, timeout=60
    ).stdout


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
    printed = _printed(path)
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


def test_axis_lines_contain_the_projected_axis(small_rig):
    from pipevision.io.rerun_log import axis_lines

    rng = np.random.default_rng(4)
    for _ in range(10):
        p = rng.uniform([-0.3, -0.3, 1.0], [0.3, 0.3, 2.5])
        d = rng.normal(size=3)
        d /= np.linalg.norm(d)
        lines = axis_lines(p, d, small_rig)
        assert set(lines) == {"left/axis", "right/axis"}
        P_cam = p + np.linspace(-0.3, 0.3, 7)[:, None] * d
        P_cam = P_cam[P_cam[:, 2] > 0.2]
        for side, cam, T in (
            ("left", small_rig.left, np.eye(4)),
            ("right", small_rig.right, small_rig.T_right_left),
        ):
            P = P_cam @ T[:3, :3].T + T[:3, 3]
            uv = P[:, :2] / P[:, 2:] * [cam.fx, cam.fy] + [cam.cx, cam.cy]  # undistorted
            line = lines[f"{side}/axis"].reshape(3)
            assert abs(np.linalg.norm(line[:2]) - 1.0) < 1e-12
            assert np.abs(uv @ line[:2] + line[2]).max() < 1e-6  # px
            off = uv[0] + 3.0 * line[:2]  # 3 px off the line along its normal
            assert abs(off @ line[:2] + line[2] - 3.0) < 1e-9


def test_general_entities_in_a_deeper_root_with_duration_stamps(tmp_path, render):
    src, frames = render
    path = tmp_path / "scene.rrd"
    series = (("velocities", "/vel"), ("errors", "/err"), ("a", "/a"), ("b", "/b"))
    log = RerunLogger(
        path, rig=src.rig, root="world/vehicle/cam", scene_origin="/world", series=series,
        stamps="duration",
    )  # fmt: skip
    log.log_pose("world", np.eye(4), static=True, xyz="FRD")
    log.log_pose("world/vehicle/cam", src.renderer.robot.T_vehicle_cam, static=True)
    for i, f in enumerate(frames):
        stamp = 100_000_000 * i
        log.log_pose("world/vehicle", np.eye(4), stamp)
        log.log_frame(f, _truth_result(src.truths[f.stamp_ns]), truth=src.truths[f.stamp_ns])
        log.log_scalars("vel", {"u": 0.1 * i, "v": -0.1}, stamp)
        log.log_scalars("err/one", 1.0 + i)
        log.log_strips3d("world/path", np.array([[0, 0, 0], [0.1 * i, 0, 0.0]]), stamp)
        log.log_strips3d("world/two", [[[0, 0, 0], [1, 0, 0]], [[0, 1, 0], [0, 1, 1]]])
        log.log_arm(np.zeros(7), stamp)
        log.log_text("status/phase", f"step {i}", stamp)
    log.clear("world/vehicle/cam/pipe", 10**9)
    log.close()
    ok, text = verify_recording(path)
    assert ok, text
    printed = _printed(path)
    for entity in (
        "/world/vehicle/cam/left/image",
        "/world/vehicle/cam/pipe/truth/0",
        "/world/vehicle/cam/arm",
        "/world/vehicle",
        "/vel/u",
        "/vel/v",
        "/err/one",
        "/world/path",
        "/world/two",
        "/status/phase",
    ):
        assert f"{entity} " in printed, entity
    assert "/world/left/image " not in printed  # everything went under the root
    with pytest.raises(PipevisionError, match="stamps must be 'timestamp' or 'duration'"):
        RerunLogger(tmp_path / "y.rrd", stamps="seconds")
