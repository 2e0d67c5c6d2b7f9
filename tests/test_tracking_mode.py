"""The tracking mode of sequences: lines searched near their prediction, with fallbacks.

Rendered at 323x241 (calib/sim scaled by 0.25): an approach (`pipevision.sim.render.approach`), the
same camera path without the pipe, and the pipeline in both modes on the same frames.
"""

from __future__ import annotations

import numpy as np
import pytest

from pipevision.errors import ConfigError, PipevisionError
from pipevision.sim.render.approach import ApproachConfig, approach_scenes
from pipevision.sim.render.renderer import Renderer
from pipevision.vision.edges.band_search import BandConfig, PredictedLines, band_box
from pipevision.vision.edges.line_filters import (
    AlphaBetaLineTracker,
    KalmanLineTracker,
    theta_rho_to_line,
)
from pipevision.vision.edges.types import angle_between_lines_deg
from pipevision.vision.frame import StereoFrame
from pipevision.vision.line_tracking import LineTrackingConfig
from pipevision.vision.pipeline import Pipeline, PipelineConfig
from pipevision.vision.pose.true_lines import axis_in_camera, true_limb_lines

N_FRAMES = 10
PERIOD_S = ApproachConfig().period_s


@pytest.fixture(scope="module")
def approach(small_rig, robot):
    """10 frames of an approach with the pipe and 4 of the same path without it."""
    renderer = Renderer(small_rig, "clear", robot=robot)
    cfg = ApproachConfig(n_frames=N_FRAMES)
    with_pipe = approach_scenes(robot.T_vehicle_cam, 0, cfg)
    without = approach_scenes(robot.T_vehicle_cam, 0, cfg, pipe=False)
    pipe = [(renderer.render(s, i), s) for i, s in enumerate(with_pipe)]
    free = {i: (renderer.render(without[i], i), without[i]) for i in range(4, 8)}
    return pipe, free


def frames_of(items, odometry: bool = False):
    return [
        StereoFrame(
            pair.left,
            pair.right,
            int(i * PERIOD_S * 1e9),
            q_arm=sc.q_arm,
            seq=i,
            T_world_cam=pair.truth.T_world_cam if odometry else None,
        )  # fmt: skip
        for i, (pair, sc) in enumerate(items)
    ]


def run(rig, robot, frames, **tracking):
    p = Pipeline(rig, PipelineConfig(line_tracking=LineTrackingConfig(**tracking)), robot=robot)
    return [p.process(f) for f in frames]


def axis_error(det, truth):
    u, p = det.axis.direction, det.axis.point
    angle = float(np.degrees(np.arccos(min(1.0, abs(u @ truth.axis_dir)))))
    w = truth.axis_point - p
    return angle, float(np.linalg.norm(w - (w @ u) * u))


def test_tracking_follows_the_approach_as_well_as_detection(small_rig, robot, approach):
    pipe, _ = approach
    frames = frames_of(pipe)
    detected = run(small_rig, robot, frames)
    tracked = run(small_rig, robot, frames, enabled=True)
    assert [d.mode for d in detected] == ["detect"] * N_FRAMES
    modes = [d.mode for d in tracked]
    assert modes[0] == "detect" and modes.count("track") >= N_FRAMES - 2
    for (pair, _), dd, dt in zip(pipe, detected, tracked, strict=True):
        truth = pair.truth.pipes[0]
        assert dd.detected and dt.detected
        a_d, e_d = axis_error(dd, truth)
        a_t, e_t = axis_error(dt, truth)
        # 323x241 images: the detection itself is ~2 cm and < 2 deg off here
        assert a_t < max(2.0 * a_d, 1.5) and e_t < e_d + 0.01
        if dt.mode == "track":
            # the tracked limbs are the detected ones (the same edges, searched in a band)
            for side in ("left", "right"):
                lt, ld = getattr(dt.stereo2d, side).lines, getattr(dd.stereo2d, side).lines
                assert angle_between_lines_deg(lt.upper.line, ld.upper.line) < 1.0
                mid = ld.upper.endpoints.mean(axis=0)
                assert abs(lt.upper.line @ np.append(mid, 1.0)) < 1.0
                # every terminal the detection finds, the tracking finds too (a terminal
                # missed near its prediction is searched as the detection does)
                for td in ld.terminals:
                    apex = td.endpoints.mean(axis=0)
                    assert min(abs(tt.line @ np.append(apex, 1.0)) for tt in lt.terminals) < 1.0


def test_every_row_says_its_mode_and_total_time(small_rig, robot, approach):
    pipe, _ = approach
    dets = run(small_rig, robot, frames_of(pipe[:3]), enabled=True)
    docs = [d.to_json() for d in dets]
    assert [doc["diagnostics"]["mode"] for doc in docs] == ["detect", "track", "track"]
    assert docs[0]["diagnostics"]["fallback"] == "no track"
    for doc in docs:
        t = doc["diagnostics"]["times_ms"]
        assert t["total"] > 0 and t["total"] >= t["axis"]
    assert docs[1]["diagnostics"]["left"]["stage"] == "track"


def test_a_full_detection_runs_every_n_frames(small_rig, robot, approach):
    pipe, _ = approach
    dets = run(small_rig, robot, frames_of(pipe[:7]), enabled=True, redetect_every=3)
    assert [d.mode for d in dets] == ["detect", "track", "track"] * 2 + ["detect"]
    assert dets[3].mode_note == "re-detection (every 3 frames)"


def test_recovery_within_two_frames_after_the_pipe_leaves_and_reenters(small_rig, robot, approach):
    pipe, free = approach
    items = [free.get(i, it) if i in (4, 5) else it for i, it in enumerate(pipe)]
    dets = run(small_rig, robot, frames_of(items), enabled=True)
    assert all(d.detected for d in dets[:4])
    assert not dets[4].detected and not dets[5].detected  # no track held onto the floor
    assert dets[4].mode == "detect" and "left" in (dets[4].mode_note or "")
    assert dets[6].detected or dets[7].detected  # found again within 2 frames
    assert dets[7].detected and dets[8].mode == "track"


def test_no_track_on_pipe_free_frames(small_rig, robot, approach):
    pipe, free = approach
    items = pipe[:4] + [free[i] for i in range(4, 8)]
    dets = run(small_rig, robot, frames_of(items), enabled=True)
    assert all(d.detected for d in dets[:4])
    assert not any(d.detected for d in dets[4:])
    reason = dets[4].mode_note or ""
    assert "ROI test" in reason or "too few edge samples" in reason


def test_odometry_predicts_the_first_tracked_frame_in_a_narrow_band(small_rig, robot, approach):
    pipe, _ = approach
    frames = frames_of(pipe[:4], odometry=True)
    p = Pipeline(
        small_rig, PipelineConfig(line_tracking=LineTrackingConfig(enabled=True)), robot=robot
    )
    p.process(frames[0])
    preds = p.sequence.predictions(frames[1])
    assert not isinstance(preds, str)
    band = p.cfg.line_tracking.band
    assert preds[0].band_px == band.band_px  # not the wide first band: the motion is known
    # the prediction is the truth of frame 1 (the last axis moved by the odometry), to < 2 px
    truth = pipe[1][0].truth
    for pred, K, T in ((preds[0], small_rig.left.K, np.eye(4)),
                       (preds[1], small_rig.right.K, small_rig.T_right_left)):  # fmt: skip
        pt, dt = axis_in_camera(T, truth.pipes[0].axis_point, truth.pipes[0].axis_dir)
        true = true_limb_lines(K, pt, dt, truth.pipes[0].radius)
        mid = pred.extent.mean(axis=0)
        for line in pred.limbs:
            off = min(abs(tl @ np.append(mid, 1.0) - line @ np.append(mid, 1.0)) for tl in true)
            assert off < 2.0
    assert p.process(frames[1]).mode == "track"


def test_a_prediction_outside_the_image_has_no_band_box(small_rig):
    cam = small_rig.left
    limbs = (np.array([0.0, 1.0, -5000.0]), np.array([0.0, -1.0, 5010.0]))
    ext = np.array([[100.0, 5000.0], [200.0, 5000.0], [100.0, 5010.0], [200.0, 5010.0]])
    pred = PredictedLines(limbs, (), ext, 5.0)
    assert band_box(pred, cam, (cam.width // 2, cam.height // 2), BandConfig(), 14.0) is None
    inside = PredictedLines(
        (np.array([0.0, 1.0, -100.0]), np.array([0.0, -1.0, 110.0])), (), ext - [0, 4900], 5.0
    )
    x0, y0, x1, y1 = band_box(inside, cam, (cam.width // 2, cam.height // 2), BandConfig(), 14.0)
    assert 0 <= x0 < x1 <= cam.width // 2 and 0 <= y0 < 50 < y1 <= cam.height // 2
    broken = PredictedLines(inside.limbs, (), np.full((4, 2), np.nan), 5.0)  # a bad track
    assert band_box(broken, cam, (cam.width // 2, cam.height // 2), BandConfig(), 14.0) is None


@pytest.mark.parametrize("cls", [AlphaBetaLineTracker, KalmanLineTracker])
def test_line_trackers_predict_a_constant_rate_across_theta_pi(cls):
    ref = np.array([160.0, 120.0])
    track = cls(ref_uv=ref)
    # theta steps 0.5 deg per frame through +-pi, rho 1 px per frame: the prediction wraps
    th0, dth, rho0 = np.pi - np.radians(3.0), np.radians(0.5), 40.0
    for i in range(30):
        track.update(theta_rho_to_line(th0 + i * dth, rho0 + i, ref), 1.0)
    pred = track.predict_line(1.0)
    true = theta_rho_to_line(th0 + 30 * dth, rho0 + 30, ref)
    assert angle_between_lines_deg(pred, true) < 0.05
    assert pred[:2] @ true[:2] > 0.99  # same sign (the pipe side)
    assert abs(pred[2] - true[2]) < 1.0


def test_tracking_config_errors_name_the_field():
    with pytest.raises(ConfigError, match="filter 'ab' unknown"):
        LineTrackingConfig(filter="ab")
    with pytest.raises(ConfigError, match="redetect_every must be >= 0"):
        LineTrackingConfig(redetect_every=-1)
    with pytest.raises(PipevisionError, match="band_px <= first_band_px"):
        BandConfig(band_px=20.0, first_band_px=10.0)


def test_the_kalman_line_filter_tracks_too(small_rig, robot, approach):
    pipe, _ = approach
    dets = run(small_rig, robot, frames_of(pipe[:5]), enabled=True, filter="kalman")
    assert [d.mode for d in dets] == ["detect"] + ["track"] * 4
    for (pair, _), d in zip(pipe, dets, strict=False):
        angle, dist = axis_error(d, pair.truth.pipes[0])
        assert angle < 2.0 and dist < 0.04


def test_a_terminal_missed_near_its_prediction_is_searched_as_detected(small_rig, robot, approach):
    pipe, _ = approach
    frames = frames_of(pipe[:2])
    p = Pipeline(
        small_rig, PipelineConfig(line_tracking=LineTrackingConfig(enabled=True)), robot=robot
    )
    p.process(frames[0])
    preds = p.sequence.predictions(frames[1])
    assert not isinstance(preds, str)
    det = p.detector.detectors[0]
    detected = det.detect(frames[1].left)
    assert detected.found and detected.lines.terminals
    # every predicted terminal moved 12 px out of the pipe: its +- 5 px band misses the end
    wrong = tuple(t - np.array([0.0, 0.0, -12.0]) for t in preds[0].terminals)
    assert wrong
    pred = PredictedLines(preds[0].limbs, wrong, preds[0].extent, 5.0)
    tracked = det.track(frames[1].left, None, pred, BandConfig())
    assert tracked.found
    for td in detected.lines.terminals:
        apex = td.endpoints.mean(axis=0)
        assert min(abs(tt.line @ np.append(apex, 1.0)) for tt in tracked.lines.terminals) < 1.0


def test_a_tracked_frames_roi_overlay_lies_on_the_detections(small_rig, robot, approach):
    """A tracked image's ROI covers its band box only: the rerun overlay places it in the
    image, on the ROI a full-frame detection of the same images finds (not stretched)."""
    from pipevision.io.rerun.draw import detection_overlays

    pipe, _ = approach
    frames = frames_of(pipe)[:3]
    tracked = run(small_rig, robot, frames, enabled=True)[2]
    detected = run(small_rig, robot, frames)[2]
    assert tracked.mode == "track" and detected.mode == "detect"
    shape = frames[2].left.shape[:2]
    for side in ("left", "right"):
        t = detection_overlays(tracked, shape)[0][f"{side}/roi"]
        d = detection_overlays(detected, shape)[0][f"{side}/roi"]
        assert t.shape == d.shape == shape and t.sum() > 100
        assert (t & d).sum() / t.sum() > 0.9, side
