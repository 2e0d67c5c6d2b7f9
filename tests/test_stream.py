"""Pose streaming: every pose after joining arrives in order, latest-only mode, stale flags."""

from __future__ import annotations

import json
import time

import numpy as np
import pytest
from stand_ins import StandIn

from pipevision.errors import PipevisionError
from pipevision.io.sources import ListSource
from pipevision.io.stream.poses import PosePublisher, PoseSubscriber, pose_message
from pipevision.runs.stream_run import run_stream
from pipevision.transforms import make_T, rot_z
from pipevision.vision.frame import StereoFrame


def _result(i: int) -> dict:
    T = make_T(rot_z(0.01 * i), [0.1 * i, 0.0, 1.5])
    return {
        "detected": True,
        "T_cam_pipe": T,
        "axis_point": T[:3, 3],
        "axis_dir": T[:3, 0],
        "radius": 0.05,
        "covariance": np.eye(6) * 1e-4,
    }


@pytest.fixture()
def pub():
    p = PosePublisher("tcp://127.0.0.1:*", heartbeat_s=0.02)
    yield p
    p.close()


def test_subscriber_receives_every_pose_after_joining_in_order(pub):
    with PoseSubscriber(pub.endpoint) as sub:
        assert sub.wait_ready(5.0)
        sent = [pub.publish(_result(i), 1000 + i, i) for i in range(300)]
        got = [sub.recv(timeout_s=5.0) for _ in range(300)]
    assert [m.seq for m in got if m] == list(range(300))
    m = got[7]
    assert m.stamp_ns == 1007 and m.valid and m.frame_id == "cam"
    np.testing.assert_allclose(m.T_cam_pipe, _result(7)["T_cam_pipe"], atol=1e-15)
    np.testing.assert_allclose(m.covariance, np.eye(6) * 1e-4)
    assert m.data["quat_xyzw"] == sent[7]["quat_xyzw"]


def test_inproc_and_ipc_endpoints(tmp_path):
    import zmq

    ctx = zmq.Context()
    for endpoint in ("inproc://poses", f"ipc://{tmp_path}/poses.sock"):
        with (
            PosePublisher(endpoint, heartbeat_s=0.02, context=ctx) as pub,
            PoseSubscriber(pub.endpoint, context=ctx) as sub,
        ):
            assert sub.wait_ready(5.0)
            pub.publish(_result(1), 5, 0)
            assert sub.recv(5.0).stamp_ns == 5
    ctx.term()


def test_conflate_keeps_only_the_newest(pub):
    with PoseSubscriber(pub.endpoint, conflate=True) as sub:
        deadline = time.monotonic() + 5
        while not sub.ready and time.monotonic() < deadline:  # first pose = connected
            pub.publish(_result(0), 0, 0)
            sub.wait_ready(0.05)
        assert sub.ready
        for i in range(1, 50):
            pub.publish(_result(i), i, i)
        time.sleep(0.2)
        m = sub.latest()
        assert m is not None and m.seq == 49
        assert sub.recv(timeout_s=0.1) is None  # no backlog in latest-only mode


def test_latest_flags_stale_poses(pub):
    with PoseSubscriber(pub.endpoint, max_age_s=0.15) as sub:
        assert sub.wait_ready(5.0)
        pub.publish(_result(3), 3, 3)
        m = sub.latest(timeout_s=5.0)
        assert m is not None and m.seq == 3 and not m.stale
        time.sleep(0.25)
        assert sub.latest().stale  # nothing newer came within max_age_s
        pub.publish(_result(4), 4, 4)
        time.sleep(0.05)
        assert not sub.latest().stale


def test_publisher_flags_slow_results_stale():
    msg = pose_message(_result(0), 1, 0, age_s=0.7, max_age_s=0.5)
    assert msg["stale"] and msg["valid"]
    none = pose_message({"detected": False, "T_cam_pipe": None}, 1, 0)
    assert not none["valid"] and none["position"] is None and not none["stale"]


def test_bind_conflict_is_a_clear_error(pub):
    with pytest.raises(PipevisionError, match="cannot bind the pose publisher"):
        PosePublisher(pub.endpoint)


def test_run_stream_publishes_each_frame(pub):
    rng = np.random.default_rng(0)
    img = rng.integers(0, 255, (8, 10, 3), dtype=np.uint8)
    frames = [StereoFrame(img, img, stamp_ns=100 * i, seq=i, source="list") for i in range(20)]

    def process(frame):
        return _result(frame.seq) if frame.seq % 2 == 0 else {"detected": False, "T_cam_pipe": None}

    with PoseSubscriber(pub.endpoint) as sub:
        assert sub.wait_ready(5.0)
        stats = run_stream(ListSource(frames), StandIn(process), pub, max_frames=15)
        got = [sub.recv(5.0) for _ in range(15)]
    assert stats.frames == 15 and stats.valid == 8 and stats.latency_median_s < 0.05
    assert [m.seq for m in got] == list(range(15))
    assert [m.valid for m in got] == [i % 2 == 0 for i in range(15)]


def axis_only_processor(calib_dir):
    """A stand-in pipeline for the CLI: the axis is seen, no pose."""
    from pipevision.calib_files import load_stereo

    rig = load_stereo(calib_dir)

    def process(frame):
        assert frame.size == rig.left.size  # the CLI saved the rendered rig as the calibration
        return {
            "detected": True,
            "T_cam_pipe": None,
            "axis_point": [0, 0, 1.5],
            "axis_dir": [1, 0, 0],
        }

    return StandIn(process)


def test_cli_stream_render_with_rerun(tmp_path, capsys):
    from pipevision.cli import main
    from pipevision.io.rerun.view import verify_recording

    rrd = tmp_path / "s.rrd"
    code = main(
        [
            "stream",
            "render",
            "--n",
            "2",
            "--scale",
            "0.25",
            "--endpoint",
            "tcp://127.0.0.1:*",
            "--start-delay",
            "0",
            "--processor",
            "test_stream:axis_only_processor",
            "--rerun",
            str(rrd),
        ]
    )
    out = capsys.readouterr().out
    assert (
        code == 0
        and "2 frames, 0 poses, 0 stale" in out
        and "publishing poses on tcp://127.0.0.1:" in out
    )
    assert verify_recording(rrd)[0]
    manifest = json.loads((tmp_path / "s.manifest.json").read_text())
    assert manifest["kind"] == "stream-recording" and manifest["inputs"] == []
    assert manifest["config"]["job"]["source"] == "render"
    assert manifest["config"]["job"]["render"]["n"] == 2
    assert len(manifest["calibration"]["sha256"]) == 64
