"""The whole vision pipeline on rendered pairs: axis, end and pose against the truth."""

from __future__ import annotations

import dataclasses
import json
import time

import numpy as np
import pytest
from conftest import expected_T_cam_pipe, make_scene

from pipevision.cli import main
from pipevision.errors import CalibrationError, ImageError
from pipevision.sim.render.files import write_pair
from pipevision.sim.render.renderer import Renderer
from pipevision.sim.render.water import water_condition
from pipevision.vision.frame import StereoFrame
from pipevision.vision.pipeline import Pipeline, PipelineConfig


@pytest.fixture(scope="module")
def rendered(sim_rig, robot):
    """Three clear full-resolution pairs, their scenes and the pipeline's detections."""
    renderer = Renderer(sim_rig, "clear", robot=robot)
    pipeline = Pipeline(sim_rig, robot=robot)
    out = []
    for seed in (11, 12, 13):
        scene = make_scene(robot, seed, arm="stowed")
        pair = renderer.render(scene, seed)
        frame = StereoFrame(
            pair.left, pair.right, seed, q_arm=scene.q_arm, gravity_cam=pair.truth.gravity_cam
        )
        out.append((pair, pipeline.process(frame)))
    return out


def axis_errors(det, truth):
    u, p = det.axis.direction, det.axis.point
    angle = np.degrees(np.arccos(min(1.0, abs(u @ truth.axis_dir))))
    w = truth.axis_point - p
    return angle, np.linalg.norm(w - (w @ u) * u)


def test_rendered_pairs_give_the_true_axis(rendered):
    for _, det in rendered:
        assert det.detected and det.axis.cameras_used == "both"
    for pair, det in rendered:
        angle, dist = axis_errors(det, pair.truth.pipes[0])
        assert angle < 0.1 and dist < 0.0075


def test_noise_free_renders_give_the_true_axis_within_a_tight_bound(sim_rig, robot):
    cond = dataclasses.replace(water_condition("clear"), read_noise=0.0, full_well_e=1e9)
    renderer = Renderer(sim_rig, cond, robot=robot)
    pipeline = Pipeline(sim_rig, robot=robot)
    for seed in (21, 22):
        scene = make_scene(robot, seed, arm=None)
        pair = renderer.render(scene, 0)
        det = pipeline.process(StereoFrame(pair.left, pair.right, 0))
        angle, dist = axis_errors(det, pair.truth.pipes[0])
        assert angle < 0.1 and dist < 0.0075


def test_end_and_pose_match_the_truth_when_an_end_is_seen(rendered):
    ends = 0
    for pair, det in rendered:
        truth = pair.truth.pipes[0]
        if det.end is None:
            continue
        ends += 1
        err = min(np.linalg.norm(det.end.point - e) for e in truth.end_points)
        assert err < 0.03
        T = det.T_cam_pipe
        assert T is not None
        R = T[:3, :3]
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-9)
        assert np.linalg.det(R) == pytest.approx(1.0)
        # z of `pipe` is gravity made orthogonal to the axis: the true frame's z, to within
        # the axis error (the roll itself is exact, from gravity)
        z_true = expected_T_cam_pipe(truth.end_points, pair.truth.gravity_cam)[:3, 2]
        assert np.degrees(np.arccos(min(1.0, R[:, 2] @ z_true))) < 0.2
        # the mid-pipe origin is near the true centre
        assert np.linalg.norm(T[:3, 3] - truth.axis_point) < 0.04
    assert ends >= 2, "both ends are in view in these scenes: most must be found"


def test_json_object_follows_the_contract(rendered):
    pair, det = rendered[0]
    doc = json.loads(json.dumps(det.to_json()))
    for key in ("detected", "axis_point", "axis_dir", "end_point", "T_cam_pipe", "radius"):
        assert key in doc
    assert doc["detected"] is True and doc["radius"] == 0.05
    assert np.linalg.norm(doc["axis_dir"]) == pytest.approx(1.0)
    assert set(doc["diagnostics"]) >= {"failed_stage", "left", "right", "times_ms", "axis"}
    # the JSON carries the detection: the true axis (up to its sign), the estimated pose
    assert abs(np.dot(doc["axis_dir"], pair.truth.pipes[0].axis_dir)) > np.cos(np.radians(0.1))
    np.testing.assert_allclose(doc["T_cam_pipe"], det.T_cam_pipe, atol=1e-6)
    assert doc["end_point"] is None or len(doc["end_point"]) == 3


def test_stage_times_add_up_within_the_total_and_the_wall_clock(sim_rig, robot, rendered):
    """Every stage is timed inside `total`, and `total` inside the caller's wall clock."""
    pair, _ = rendered[0]
    frame = StereoFrame(pair.left, pair.right, 0, gravity_cam=pair.truth.gravity_cam)
    pipeline = Pipeline(sim_rig, robot=robot)
    t0 = time.perf_counter()
    times = pipeline.process(frame).times_ms
    wall_ms = (time.perf_counter() - t0) * 1e3
    stages = {k: v for k, v in times.items() if k != "total"}
    sides = {f"{s}_{k}" for s in ("left", "right") for k in ("resize", "grey", "roi", "edges")}
    assert set(stages) == {"arm_mask", "axis", "end_frames"} | sides
    assert all(np.isfinite(v) and v >= 0 for v in stages.values()) and times["left_edges"] > 0
    assert sum(stages.values()) <= times["total"] <= wall_ms


def test_without_gravity_the_pose_is_null_and_says_why(sim_rig, robot, rendered):
    pair, _ = rendered[0]
    det = Pipeline(sim_rig, robot=robot).process(StereoFrame(pair.left, pair.right, 0))
    assert det.detected and det.T_cam_pipe is None
    assert "gravity" in det.to_json()["diagnostics"]["frames"]


def test_no_pipe_is_a_normal_outcome_with_the_failed_stage(sim_rig, robot):
    scene = dataclasses.replace(make_scene(robot, 3, arm=None), pipes=())
    pair = Renderer(sim_rig, "clear", robot=robot).render(scene, 0)
    det = Pipeline(sim_rig, robot=robot).process(StereoFrame(pair.left, pair.right, 0))
    doc = det.to_json()
    assert not doc["detected"] and doc["axis_point"] is None and doc["T_cam_pipe"] is None
    assert doc["diagnostics"]["failed_stage"] == "lines"
    assert doc["diagnostics"]["left"]["reason"]


def test_one_camera_alone_gives_the_axis(sim_rig, robot, rendered):
    pair, _ = rendered[1]
    blank = np.zeros_like(pair.right)
    det = Pipeline(sim_rig, robot=robot).process(StereoFrame(pair.left, blank, 0))
    assert det.detected and det.axis.cameras_used == "left"
    angle, dist = axis_errors(det, pair.truth.pipes[0])
    assert angle < 1.0 and dist < 0.03


def test_images_of_the_wrong_size_are_refused(sim_rig, robot):
    img = np.zeros((480, 640, 3), np.uint8)
    with pytest.raises(ImageError, match="calibration is for 1292x964 images, got 640x480"):
        Pipeline(sim_rig, robot=robot).process(StereoFrame(img, img, 0))


def test_tracking_pipeline_reports_a_valid_track_after_two_hits(sim_rig, robot, rendered):
    pair, _ = rendered[2]
    p = Pipeline(sim_rig, PipelineConfig(track_pose=True), robot=robot)
    frame = StereoFrame(pair.left, pair.right, 0, gravity_cam=pair.truth.gravity_cam)
    states = [p.process(frame).track for _ in range(3)]
    assert [s.valid for s in states] == [False, True, True]


def test_detect_command_prints_the_json_object(tmp_path, capsys, rendered):
    pair, _ = rendered[0]
    write_pair(pair, tmp_path)
    g = ",".join(f"{x:.6f}" for x in pair.truth.gravity_cam)
    code = main(
        ["detect", "--calib", str(tmp_path / "calib"), str(tmp_path / "left.png"),
         str(tmp_path / "right.png"), "--gravity", g, "--json"]
    )  # fmt: skip
    assert code == 0
    doc = json.loads(capsys.readouterr().out)
    angle = np.degrees(np.arccos(abs(np.dot(doc["axis_dir"], pair.truth.pipes[0].axis_dir))))
    assert doc["detected"] and angle < 0.3
    assert np.array(doc["T_cam_pipe"]).shape == (4, 4)


def test_detect_command_errors_name_the_problem(tmp_path, capsys, rendered):
    pair, _ = rendered[0]
    write_pair(pair, tmp_path)
    assert main(["detect", "--calib", str(tmp_path / "nope"), "a.png", "b.png"]) == 3
    assert "nope" in capsys.readouterr().err
    calib = str(tmp_path / "calib")
    assert main(["detect", "--calib", calib, str(tmp_path / "left.png"), "missing.png"]) == 3
    assert "missing.png: no such image file" in capsys.readouterr().err
    assert main(["detect", "--calib", calib, "l.png", "r.png", "--gravity", "1,2"]) == 2
    assert "--gravity: expected 3 comma-separated" in capsys.readouterr().err


def test_missing_calibration_raises_calibration_error(tmp_path):
    with pytest.raises(CalibrationError):
        Pipeline.from_calib(tmp_path / "absent")


def test_detect_command_logs_a_valid_rerun_recording(tmp_path, capsys, rendered):
    from pipevision.io.rerun.view import verify_recording

    pair, _ = rendered[0]
    write_pair(pair, tmp_path)
    rrd = tmp_path / "detect.rrd"
    code = main(
        ["detect", "--calib", str(tmp_path / "calib"), str(tmp_path / "left.png"),
         str(tmp_path / "right.png"), "--rerun", str(rrd)]
    )  # fmt: skip
    assert code == 0 and rrd.stat().st_size > 10_000
    ok, message = verify_recording(rrd)
    assert ok, message


def test_pose_covariance_is_consistent_and_reaches_the_stream_message(rendered):
    from pipevision.io.stream.poses import pose_message

    pair, det = next((p, d) for p, d in rendered if d.T_cam_pipe is not None)
    C = np.array(det.to_json()["covariance"])
    assert C.shape == (6, 6)
    np.testing.assert_allclose(C, C.T, atol=1e-15)
    assert np.all(np.linalg.eigvalsh(C) > -1e-15)
    sigma_p = np.sqrt(np.diag(C[:3, :3]))
    assert np.all(sigma_p < 0.05) and np.all(sigma_p > 1e-6)  # mm to cm, as the errors are
    # the roll about the pipe axis (x of `pipe`) has the configured gravity error
    x = det.T_cam_pipe[:3, 0]
    assert np.sqrt(x @ C[3:, 3:] @ x) == pytest.approx(np.radians(0.5), rel=0.05)
    msg = pose_message(det.to_json(), det.stamp_ns, det.seq)
    assert msg["valid"] and np.allclose(msg["covariance"], C)


def test_rerun_overlays_carry_the_roi_and_arm_masks_and_lines(sim_rig, robot):
    from pipevision.io.rerun.log import detection_overlays

    renderer = Renderer(sim_rig.scaled(0.5), "clear", robot=robot)
    scene = make_scene(robot, 0, arm="reach", under_gripper=True)
    pair = renderer.render(scene, 0)
    det = Pipeline(renderer.out_rig, robot=robot).process(
        StereoFrame(pair.left, pair.right, 0, q_arm=scene.q_arm)
    )
    masks, lines = detection_overlays(det, pair.left.shape[:2])
    assert {"left/roi", "left/arm", "right/arm"} <= set(masks)
    arm = pair.truth.left.arm_mask
    assert masks["left/arm"].shape == arm.shape
    assert (masks["left/arm"] & arm).sum() > 0.95 * arm.sum(), "the arm mask covers the arm"
    assert lines["left/fitted"].shape[1] == 3
