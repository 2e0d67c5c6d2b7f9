"""The pipeline behind flat ports: housing.yaml switches the pose stage to water rays."""

from __future__ import annotations

import shutil

import numpy as np
import pytest
from conftest import REPO, make_scene

from pipevision.calib_files import load_stereo
from pipevision.calib_files.housing import load_housing
from pipevision.errors import CalibrationError
from pipevision.sim.render.renderer import Renderer
from pipevision.vision.frame import StereoFrame
from pipevision.vision.pipeline import Pipeline

PORT = REPO / "calib" / "sim_port"


@pytest.fixture(scope="module")
def port_runs(robot):
    """Two half-resolution pairs rendered through the ports, detected with both models."""
    housing = load_housing(PORT).scaled(0.5)
    approx = load_stereo(PORT).scaled(0.5)  # the in-water pinhole approximation
    renderer = Renderer(housing.lens_rig(), "clear", robot=robot, housing=housing)
    pinhole = Pipeline(approx, robot=robot)
    flat = Pipeline(approx, robot=robot, housing=housing)
    out = []
    for seed in (2, 3):
        scene = make_scene(robot, seed, arm="stowed")
        pair = renderer.render(scene, seed)
        frame = StereoFrame(
            pair.left, pair.right, seed, q_arm=scene.q_arm, gravity_cam=pair.truth.gravity_cam
        )
        out.append((pair.truth.pipes[0], pinhole.process(frame), flat.process(frame)))
    return out


def _errors(det, truth):
    u, p = det.axis.direction, det.axis.point
    w = truth.axis_point - p
    dist = np.linalg.norm(w - (w @ u) * u)
    end = min(np.linalg.norm(det.end.point - e) for e in truth.end_points)
    return dist, end


@pytest.mark.slow
def test_flat_port_model_removes_the_pinhole_bias(port_runs):
    for truth, pinhole, flat in port_runs:
        assert pinhole.detected and flat.detected and flat.end is not None
        d_pin, e_pin = _errors(pinhole, truth)
        d_flat, e_flat = _errors(flat, truth)
        assert d_pin > 0.006 and e_pin > 0.01  # the in-water pinhole: ~1 cm off
        assert d_flat < 0.4 * d_pin and d_flat < 0.004
        assert e_flat < 0.4 * e_pin and e_flat < 0.004
        assert flat.axis.method.startswith("rays") and flat.axis.cameras_used == "both"


@pytest.mark.slow
def test_json_names_the_camera_model(port_runs):
    _, pinhole, flat = port_runs[0]
    assert pinhole.to_json()["diagnostics"]["camera_model"] == "pinhole"
    doc = flat.to_json()
    assert doc["diagnostics"]["camera_model"] == "flat_port"
    assert doc["diagnostics"]["axis"]["planes"] == flat.axis.n_planes > 100


def test_from_calib_reads_the_housing(tmp_path, robot):
    assert Pipeline.from_calib(PORT, robot=False).ports is not None
    assert Pipeline.from_calib(REPO / "calib" / "sim", robot=False).ports is None
    # a housing for other images than left.yaml is refused, naming both
    shutil.copytree(PORT, tmp_path / "c")
    text = (tmp_path / "c" / "housing.yaml").read_text()
    (tmp_path / "c" / "housing.yaml").write_text(
        text.replace("image_width: 1292", "image_width: 646")
    )
    with pytest.raises(CalibrationError, match="646x964"):
        Pipeline.from_calib(tmp_path / "c", robot=False)
