"""The trial recording: through RerunLogger, with the pipeline's overlays, and its JSON form."""

from __future__ import annotations

import re
import subprocess

import numpy as np
from conftest import OVER_PIPE

from pipevision.io.rerun.view import rerun_executable, verify_recording
from pipevision.mission.loop import Trial
from pipevision.mission.perception import PipeMeasurement, measurement_from_json
from pipevision.mission.recording import CAM_ROOT, TrialRecorder, measurement_json
from pipevision.mission.trial import TrialConfig


def _entities(path) -> set[str]:
    out = subprocess.run(
        [rerun_executable(), "rrd", "print", str(path)], capture_output=True, text=True, timeout=60
    ).stdout
    return set(re.findall(r"(/[\w/]+) ", out))


def test_pipeline_pairs_are_recorded_with_masks_lines_and_mission_series(tmp_path):
    rec = TrialRecorder(tmp_path / "p.rrd")
    trial = Trial(OVER_PIPE, TrialConfig(seed=2, image_scale=0.25, perception="pipeline"),
                  recorder=rec)  # fmt: skip
    for _ in range(11):  # pairs at steps 0, 5 and 10
        trial.step()
    assert trial.metrics.n_pairs == 3
    assert trial.perception.last_detection is not None
    rec.close()
    ok, text = verify_recording(tmp_path / "p.rrd")
    assert ok, text
    ents = _entities(tmp_path / "p.rrd")
    for side in ("left", "right"):
        for leaf in ("image", "masks", "lines/fitted", "lines/axis"):
            assert f"/{CAM_ROOT}/{side}/{leaf}" in ents, (side, leaf)
    for e in (
        f"/{CAM_ROOT}/pipe/truth/0",
        f"/{CAM_ROOT}/arm",
        "/pose/truth/x",
        "/world/vehicle",
        "/world/vehicle_nav",
        "/world/paths/ee",
        "/activation/ee_position",
        "/vehicle/u/feedback",
        "/arm/qdot_ref/joint_7",
        "/ee_error/to_axis_m",
        "/gripper/current_A",
        "/status/phase",
    ):
        assert e in ents, e
    assert "/world/left/image" not in ents  # nothing left in the old camera-rooted layout
    size_B = (tmp_path / "p.rrd").stat().st_size
    assert rec.size_summary() == (
        f"{size_B / 1e6:.1f} MB, 3 stereo pairs, {size_B / 3e3:.0f} kB per pair"
    )


def test_closing_an_unused_recorder_writes_a_valid_file(tmp_path):
    path = TrialRecorder(tmp_path / "empty.rrd").close()
    assert path.is_file()


def test_measurement_json_round_trip(small_rig):
    rng = np.random.default_rng(3)
    for _ in range(5):
        d = rng.normal(size=3)
        d /= np.linalg.norm(d)
        T = np.eye(4)
        T[:3, 0] = d
        T[:3, 3] = rng.uniform([-0.2, -0.2, 1.0], [0.2, 0.2, 2.0])
        end = T[:3, 3] - 0.5 * d
        m = PipeMeasurement(1.5, True, T[:3, 3], d, np.eye(6), end, 0.01, T)
        doc = measurement_json(m, 0.05)
        back = measurement_from_json(doc, 1.5, small_rig)
        assert back.valid and doc["radius"] == 0.05
        for a, b in ((back.axis_point, m.axis_point), (back.axis_dir, m.axis_dir),
                     (back.end_point, m.end_point), (back.T_cam_pipe, m.T_cam_pipe)):  # fmt: skip
            np.testing.assert_allclose(a, b, atol=1e-12)
    miss = measurement_json(PipeMeasurement(2.0, False, reason="colour ROI 3 px"), 0.05)
    assert miss["detected"] is False and miss["diagnostics"] == {"reason": "colour ROI 3 px"}
    assert not measurement_from_json(miss, 2.0, small_rig).valid


def test_the_detection_becomes_the_measurement_its_json_would(small_rig, robot):
    """In one process the pipeline's Detection is measured as it is; a pose message of the same
    detection (its JSON, another process) gives the same measurement, to the last bit."""
    from conftest import make_scene

    from pipevision.mission.perception import PipelinePerception
    from pipevision.sim.render.renderer import Renderer

    renderer = Renderer(small_rig, "clear", robot=robot)
    perception = PipelinePerception(renderer.out_rig)
    measured = 0
    for seed in range(4):
        scene = make_scene(robot, seed, arm="reach")
        pair = renderer.render(scene, seed=seed)
        m = perception.measure(pair, 0.1 * seed, np.asarray(scene.q_arm), pair.truth.gravity_cam)
        det = perception.last_detection
        assert det is not None and det.stamp_ns == round(0.1 * seed * 1e9)
        back = measurement_from_json(det.to_json(), 0.1 * seed, renderer.out_rig)
        assert m.valid == back.valid == det.detected
        if not m.valid:
            assert det.failed_stage is not None and det.failed_stage in m.reason
            continue
        measured += 1
        for a, b in ((m.axis_point, back.axis_point), (m.axis_dir, back.axis_dir),
                     (m.cov_axis, back.cov_axis), (m.end_point, back.end_point),
                     (m.T_cam_pipe, back.T_cam_pipe)):  # fmt: skip
            assert (a is None) == (b is None) and (a is None or np.array_equal(a, b))
        assert m.sigma_end_m == back.sigma_end_m
    assert measured >= 2
