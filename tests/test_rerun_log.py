"""Rerun logging: a saved recording passes `rerun rrd verify` and holds the blueprint's entities."""

from __future__ import annotations

import subprocess

import numpy as np
import pytest

from pipevision.errors import PipevisionError
from pipevision.io.rerun.draw import axis_lines, line_segment, quat_z_to
from pipevision.io.rerun.log import RerunLogger
from pipevision.io.rerun.view import rerun_executable, verify_recording


@pytest.fixture(scope="module")
def render():
    from pipevision.sim.render.render_source import RenderSource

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


def test_line_segment_lies_on_the_line_and_spans_the_image():
    rng = np.random.default_rng(2)
    w, h = 640, 480
    for _ in range(20):
        theta = rng.uniform(0, np.pi)
        a, b = np.cos(theta), np.sin(theta)
        u0, v0 = rng.uniform(100, 540), rng.uniform(100, 380)
        line = np.array([a, b, -(a * u0 + b * v0)])
        seg = line_segment(line, w, h)
        assert seg is not None and seg.shape == (2, 2)
        assert np.abs(seg @ line[:2] + line[2]).max() < 1e-9  # px
        # both end points on the image border: the segment crosses the whole image
        on_border = (np.minimum(np.abs(seg), np.abs(seg - [w, h])) < 1e-6).any(axis=1)
        assert on_border.all()
    assert line_segment([0.0, 1.0, 5000.0], w, h) is None  # outside the image


def test_quat_takes_z_onto_the_direction():
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(0)
    for d in [*rng.normal(size=(10, 3)), np.array([0, 0, -1.0]), np.array([0, 0, 1.0])]:
        d = d / np.linalg.norm(d)
        R = Rotation.from_quat(quat_z_to(d)).as_matrix()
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


def _read_back(path, entity: str | None, column: str, blueprint: bool = False) -> list:
    """The rows of `column` at `entity` (None: any) in a saved recording or its blueprint."""
    from rerun.chunk import RrdReader

    reader = RrdReader(path)
    store = reader.blueprints()[0] if blueprint else None
    values = []
    for chunk in reader.stream(store=store).to_chunks():
        rb = chunk.to_record_batch()
        if entity in (None, chunk.entity_path) and column in rb.schema.names:
            values += rb.column(column).to_pylist()
    return values


def test_logged_pinhole_projects_onto_the_logged_image_near_a_corner(tmp_path, small_rig):
    """A 3D point seen near the image corner: the logged Pinhole's projection lands on it.

    The raw image shows a bright dot where the camera model (with its lens distortion) puts
    the point; the recording's image, decoded back, must show it where rerun's pure pinhole
    (the logged image_from_camera) projects the point, which it would miss by the distortion
    (several px here) if raw images were logged under that pinhole.
    """
    from pipevision.vision.frame import StereoFrame

    cam = small_rig.left
    w, h = cam.width, cam.height
    K = np.asarray(cam.K, float)
    for corner in ((0.07, 0.08), (0.93, 0.92)):
        uv_pinhole = np.array([corner[0] * w, corner[1] * h])
        P_cam = np.linalg.solve(K, [*uv_pinhole, 1.0]) * 1.5  # 1.5 m deep on that ray
        uv_raw = cam.project(P_cam)[0]
        assert np.linalg.norm(uv_raw - uv_pinhole) > 3.0  # the distortion matters here
        raw = np.full((h, w, 3), 60, np.uint8)
        cv2_circle(raw, uv_raw, 2.5)
        path = tmp_path / f"pin_{corner[0]}.rrd"
        log = RerunLogger(path, rig=small_rig, jpeg_quality=None, robot=False)
        log.log_frame(StereoFrame(raw, raw.copy(), 0, seq=0))
        log.close()
        (k_flat,) = _read_back(path, "/world/left", "Pinhole:image_from_camera")
        K_logged = np.asarray(k_flat, float).reshape(3, 3).T  # rerun stores it column-major
        x = K_logged @ P_cam
        projected = x[:2] / x[2]
        (buffer,) = _read_back(path, "/world/left/image", "Image:buffer")
        logged = np.asarray(buffer, np.uint8).reshape(h, w, 3).astype(float).sum(axis=2)
        ys, xs = np.nonzero(logged > 3 * 150)
        weights = logged[ys, xs]
        centroid = np.array([xs @ weights, ys @ weights]) / weights.sum()
        assert np.linalg.norm(centroid - projected) < 0.5, (centroid, projected, uv_raw)


def cv2_circle(img, uv, radius_px: float) -> None:
    """A white anti-aliased disc at sub-pixel (u, v) (4 fractional bits)."""
    import cv2

    c = tuple(int(round(x * 16)) for x in uv)
    cv2.circle(img, c, int(round(radius_px * 16)), (255, 255, 255), -1, cv2.LINE_AA, shift=4)


def test_masks_keep_the_background_clear_and_the_blueprint_names_the_eye(tmp_path, render):
    from pipevision.io.rerun.blueprint import CAM_EYE, MASK_CLASSES, TIMELINE

    assert MASK_CLASSES[0][0] == 0 and MASK_CLASSES[0][2][3] == 0  # class 0 fully transparent
    assert len({c[2] for c in MASK_CLASSES}) == len(MASK_CLASSES)  # distinct colours
    src, frames = render
    path = tmp_path / "m.rrd"
    log = RerunLogger(path, rig=src.rig)
    truth = src.truths[frames[0].stamp_ns]
    masks = {"left/roi": truth.left.pipe_mask(0), "left/arm": truth.left.arm_mask}
    log.log_frame(frames[0], masks=masks)
    log.close()
    (ctx,) = _read_back(path, "/world", "AnnotationContext:context")
    colors = {d["class_id"]: d["class_description"]["info"]["color"] for d in ctx[0]}
    assert colors[0] & 0xFF == 0  # RGBA packed: alpha 0
    import cv2

    (png,) = _read_back(path, "/world/left/masks", "EncodedImage:blob")
    bgra = cv2.imdecode(np.asarray(png, np.uint8).ravel(), cv2.IMREAD_UNCHANGED)
    assert bgra.shape == (*truth.left.arm_mask.shape, 4)
    rgba = {tuple(c) for c in bgra[:, :, [2, 1, 0, 3]].reshape(-1, 4)}
    assert rgba <= {(0, 0, 0, 0), MASK_CLASSES[1][2], MASK_CLASSES[2][2]}
    assert (bgra[:, :, 3] == 0).mean() > 0.3  # the background: transparent
    assert MASK_CLASSES[2][2] in rgba  # the arm is in view
    assert _read_back(path, "/world/right/masks", "Clear:is_recursive")  # none on the right
    labels = _read_back(path, "/world/left/legend", "Points2D:labels")[0]
    assert any("ROI" in x for x in labels) and any("arm" in x for x in labels)
    # labels are centred on their dots: the longest needs room on the left (half of it at
    # ~7 UI points a character, the image shown 300 points wide or more)
    (xy,) = _read_back(path, "/world/left/legend", "Points2D:positions")
    w = truth.left.arm_mask.shape[1]
    room_points = min(x for x, _ in xy) / w * 300
    assert room_points > 0.5 * 7 * max(len(x) for x in labels)
    assert max(x for x, _ in xy) < 0.4 * w  # inside the corner the browser test leaves out
    assert _read_back(path, None, "TimePanelBlueprint:timeline", blueprint=True) == [[TIMELINE]]
    (eye_at,) = _read_back(path, None, "EyeControls3D:position", blueprint=True)
    np.testing.assert_allclose(np.ravel(eye_at), CAM_EYE.position)
    # both camera panels open on the whole image (legend in its corner included)
    ranges = _read_back(path, None, "VisualBounds2D:range", blueprint=True)
    w, h = src.rig.left.width, src.rig.left.height
    assert len(ranges) == 2
    for (r,) in ranges:
        assert r == {"x_range": [0.0, w], "y_range": [0.0, h]}


def test_eye_frames_the_points_from_above_and_across_their_line():
    from pipevision.io.rerun.blueprint import eye_looking_at

    rng = np.random.default_rng(7)
    up = np.array([0.0, 0.0, -1.0])  # NED
    for _ in range(10):
        P = rng.uniform(-5, 5, size=(4, 3))
        eye = eye_looking_at(P, up)
        centre, pos = P.mean(axis=0), np.array(eye.position)
        np.testing.assert_allclose(eye.look_target, centre, atol=1e-12)
        view = centre - pos
        extent = np.linalg.norm(P.max(axis=0) - P.min(axis=0))
        assert np.linalg.norm(view) >= 1.3 * extent - 1e-9  # far enough to frame them
        assert (pos - centre) @ up > 0  # above them
        span = P[-1] - P[0]
        span -= (span @ up) * up
        # looking across the first-to-last line: both ends side by side on screen
        assert abs(view @ span) < 1e-9 * np.linalg.norm(view) * np.linalg.norm(span) + 1e-9


def test_a_subtree_is_cleared_entity_by_entity(tmp_path):
    """Rerun 0.47 deprecates recursive clears: clear() logs a flat one on each logged entity."""
    import warnings

    import rerun as rr

    log = RerunLogger(tmp_path / "c.rrd")
    for path in ("a/b", "a/b/c", "a/bx", "z"):
        log.log_strips3d(path, np.zeros((2, 3)), 0)
    assert log.rec.under("/a/b/") == ["a/b", "a/b/c"]  # not a/bx
    calls = []
    log.rec.log = lambda p, e, *x, **k: calls.append((p, e))  # type: ignore[method-assign]
    with warnings.catch_warnings():
        warnings.simplefilter("error", DeprecationWarning)
        log.clear("a/b", 10)
        log.clear("z", 10, recursive=False)
    assert [p for p, _ in calls] == ["a/b", "a/b/c", "z"]
    assert all(isinstance(e, rr.Clear) for _, e in calls)
    assert all(bool(np.asarray(e.is_recursive.as_arrow_array()).any()) is False for _, e in calls)
    log.close()
