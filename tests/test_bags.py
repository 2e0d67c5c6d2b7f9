"""Bags: rendered frames written as ROS 1 / ROS 2 bags, read back, processed into poses."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore
from stand_ins import StandIn

from pipevision.errors import BagFormatError
from pipevision.io.bags.motion import BagMotion, imu_rotation
from pipevision.io.bags.reader import decode_image, open_bag
from pipevision.io.bags.source import BagConfig, BagSource
from pipevision.io.bags.stamps import StampMatcher
from pipevision.io.bags.topics import COMPRESSED, IMAGE, discover_topics
from pipevision.io.bags.writer import POSE_TOPIC, STATUS_TOPIC, truth_path, write_stereo_bag
from pipevision.io.results import read_rows
from pipevision.runs.process_bag import ProcessBagConfig, process_bag, process_bags
from pipevision.sim.render.render_source import make_sample_bag
from pipevision.vision.frame import StereoFrame

N = 4


# -- the stand-in processor: the renderer's truth, looked up by stamp ---------------------------


def _truths(bag: str) -> dict[int, dict]:
    lines = truth_path(bag).read_text().splitlines()
    return {int(d["stamp_ns"]): d for d in map(json.loads, lines)}


def truth_processor(calib_dir: Path):
    """Factory of a processor that answers with the renderer's truth of the frame's stamp.

    It also checks what a real pipeline relies on: gravity and joints arrive with the frame.
    """
    cache: dict[str, dict[int, dict]] = {}
    calls = [0]

    def process(frame: StereoFrame) -> dict:
        calls[0] += 1
        if calls[0] == INTERRUPT_AT[0]:
            raise KeyboardInterrupt
        truth = cache.setdefault(frame.source, _truths(frame.source))[frame.stamp_ns]
        assert frame.gravity_cam is not None and frame.q_arm is not None
        p = np.asarray(truth["end_points"][0])
        return {
            "detected": True,
            "axis_point": truth["axis_point"],
            "axis_dir": truth["axis_dir"],
            "end_point": p.tolist(),
            "T_cam_pipe": truth["T_cam_pipe"],
            "radius": truth["radius"],
            "diagnostics": {
                "gravity_error": float(np.linalg.norm(frame.gravity_cam - truth["gravity_cam"])),
                "mean_bgr": float(frame.left.mean()),
            },
        }

    return StandIn(process)


INTERRUPT_AT = [0]  # > 0: truth_processor stops the run (Ctrl-C) at this call


def interrupting(at: int):
    """truth_processor stops the run (KeyboardInterrupt) at its `at`-th frame, then no more."""
    import contextlib

    @contextlib.contextmanager
    def scope():
        INTERRUPT_AT[0] = at
        try:
            yield
        finally:
            INTERRUPT_AT[0] = 0

    return scope()


# -- fixtures -------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def rendered():
    from pipevision.sim.render.render_source import RenderSource

    src = RenderSource(n=N, seed=3, arm="reach")
    return src, list(src)


@pytest.fixture(scope="module")
def bags(tmp_path_factory):
    """Sample bags of N rendered pairs in the formats a user meets."""
    root = tmp_path_factory.mktemp("bags")
    out = {}
    for fmt, image in (
        ("ros1", "raw"),
        ("mcap", "raw"),
        ("mcap", "compressed"),
        ("ros1", "compressed"),
    ):
        name = f"{fmt}_{image}" + (".bag" if fmt == "ros1" else "")
        out[(fmt, image)] = make_sample_bag(root / name, n=N, fmt=fmt, image=image, seed=3)
    return out


def _R_cam_imu():
    from pipevision.robot import RobotModel

    return imu_rotation("vehicle", RobotModel.load().T_vehicle_cam)


# -- reading ------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "key", [("ros1", "raw"), ("mcap", "raw"), ("mcap", "compressed"), ("ros1", "compressed")]
)
def test_bag_round_trip_frames(bags, rendered, key):
    src, frames = rendered
    bag = BagSource(bags[key], motion=BagMotion(_R_cam_imu(), None))
    assert bag.types[bag.topics.left] == (COMPRESSED if key[1] == "compressed" else IMAGE)
    assert bag.topics.left_info == "/stereo/left/camera_info"
    assert (bag.topics.joints, bag.topics.imu) == ("/joint_states", "/imu/data")
    got = list(bag)
    assert len(bag) == N and [f.seq for f in got] == list(range(N))
    assert [f.stamp_ns for f in got] == [f.stamp_ns for f in frames]
    for g, f in zip(got, frames, strict=True):
        for a, b in ((g.left, f.left), (g.right, f.right)):
            diff = np.abs(a.astype(int) - b).mean()
            assert diff == 0 if key[1] == "raw" else diff < 3.5  # JPEG quality 95, noisy image
        np.testing.assert_allclose(g.q_arm, f.q_arm, atol=1e-12)
        np.testing.assert_allclose(g.gravity_cam, f.gravity_cam, atol=1e-9)
    assert bag.stats == {
        "pairs": N,
        "unmatched_left": 0,
        "unmatched_right": 0,
        "skipped": 0,
        "faults": 0,
    }


@pytest.mark.parametrize("encoding", ["rgb8", "mono8", "bgra8", "mono16", "bgr16", "bayer_rggb8"])
def test_image_encodings_decode_to_bgr(tmp_path, rendered, encoding):
    import cv2

    f = rendered[1][0]
    bag = write_stereo_bag(tmp_path / "e.bag", [f], fmt="ros1", encoding=encoding)
    (g,) = list(BagSource(bag))
    assert g.left.dtype == np.uint8 and g.left.shape == f.left.shape
    expect = f.left
    if encoding.startswith("mono"):
        expect = np.repeat(cv2.cvtColor(f.left, cv2.COLOR_BGR2GRAY)[:, :, None], 3, axis=2)
    err = np.abs(g.left.astype(int) - expect).mean()
    assert err < (6.0 if encoding.startswith("bayer") else 1.0), err


def test_unknown_encoding_is_a_bag_format_error():
    ts = get_typestore(Stores.ROS2_HUMBLE)
    Image = ts.types["sensor_msgs/msg/Image"]
    Header = ts.types["std_msgs/msg/Header"]
    Time = ts.types["builtin_interfaces/msg/Time"]
    h = Header(stamp=Time(sec=0, nanosec=0), frame_id="cam")
    data = np.zeros(4 * 4 * 4, np.uint8)
    for enc in ("yuv444_fancy", "32FC1"):
        msg = Image(header=h, height=4, width=4, encoding=enc, is_bigendian=0, step=16, data=data)
        with pytest.raises(BagFormatError, match=f"encoding/format '{enc}'"):
            decode_image(msg, "test")
    short = Image(
        header=h, height=4, width=4, encoding="bgr8", is_bigendian=0, step=12, data=data[:20]
    )
    with pytest.raises(BagFormatError, match="20 data bytes"):
        decode_image(short, "test")


def test_padded_rows_are_cropped():
    ts = get_typestore(Stores.ROS1_NOETIC)
    T = ts.types
    h = T["std_msgs/msg/Header"](
        seq=0, stamp=T["builtin_interfaces/msg/Time"](sec=0, nanosec=0), frame_id=""
    )
    img = np.random.default_rng(0).integers(0, 255, (3, 5, 3), dtype=np.uint8)
    padded = np.zeros((3, 20), np.uint8)
    padded[:, :15] = img.reshape(3, 15)
    msg = T["sensor_msgs/msg/Image"](
        header=h, height=3, width=5, encoding="bgr8", is_bigendian=0, step=20, data=padded.ravel()
    )
    np.testing.assert_array_equal(decode_image(msg, "t"), img)


# -- topics and stamps ----------------------------------------------------------------------------


def test_discover_topics_conventions_and_errors():
    types = {
        "/stereo/left/image_raw": IMAGE,
        "/stereo/right/image_raw": IMAGE,
        "/stereo/left/image_raw/compressed": COMPRESSED,
        "/stereo/right/image_raw/compressed": COMPRESSED,
        "/stereo/left/camera_info": "sensor_msgs/msg/CameraInfo",
        "/robot/joint_states": "sensor_msgs/msg/JointState",
    }
    t = discover_topics(types)
    assert (t.left, t.right, t.left_info, t.joints, t.imu) == (
        "/stereo/left/image_raw",
        "/stereo/right/image_raw",
        "/stereo/left/camera_info",
        "/robot/joint_states",
        None,
    )
    assert t.right_info is None
    t = discover_topics(types, left="/stereo/left/image_raw/compressed")
    assert t.right == "/stereo/right/image_raw/compressed"
    assert t.left_info == "/stereo/left/camera_info"
    only_compressed = {k: v for k, v in types.items() if v != IMAGE}
    assert discover_topics(only_compressed).left.endswith("/compressed")
    with pytest.raises(BagFormatError, match=r"(?s)no camera images.*/robot/joint_states"):
        discover_topics({"/robot/joint_states": "sensor_msgs/msg/JointState"})
    with pytest.raises(BagFormatError, match=r"(?s)no stereo pair .*among /cam/left/image"):
        discover_topics({"/cam/left/image": IMAGE, "/cam/right/image": COMPRESSED})
    with pytest.raises(BagFormatError, match="is not in the bag"):
        discover_topics(types, left="/cam/left/image")
    with pytest.raises(BagFormatError, match="is a sensor_msgs/msg/JointState"):
        discover_topics(types, imu="/robot/joint_states")
    two = {**types, "/cam2/left/image_raw": IMAGE, "/cam2/right/image_raw": IMAGE}
    with pytest.raises(BagFormatError, match="several stereo pairs"):
        discover_topics(two)


def test_stamp_matcher_pairs_within_tolerance_and_counts_the_rest():
    rng = np.random.default_rng(7)
    period, tol = 33_000_000, 4_000_000
    stamps = np.arange(200) * period
    keep_l, keep_r = rng.random(200) > 0.1, rng.random(200) > 0.1
    jitter = rng.integers(-3_000_000, 3_000_000, 200)
    events = [(int(t), 0, i) for i, t in enumerate(stamps) if keep_l[i]]
    events += [
        (int(t + j), 1, i) for i, (t, j) in enumerate(zip(stamps, jitter, strict=True)) if keep_r[i]
    ]
    # bag order: by receive time, right images arriving a little late
    events.sort(key=lambda e: e[0] + (2_000_000 if e[1] else 0))
    m = StampMatcher(tol)
    pairs = [p for t, side, i in events if (p := m.push(side, t, i)) is not None]
    m.finish()
    both = keep_l & keep_r
    assert [(li, ri) for _, li, ri in pairs] == [(i, i) for i in np.flatnonzero(both)]
    assert m.unmatched == [int((keep_l & ~keep_r).sum()), int((keep_r & ~keep_l).sum())]


def test_unmatched_frames_are_counted(tmp_path, rendered):
    frames = rendered[1]
    bag = write_stereo_bag(
        tmp_path / "u", frames, fmt="mcap", drop_right={1}, right_offset_ns=3_000_000
    )
    src = BagSource(bag)
    assert [f.seq for f in src] == [0, 1, 2] and src.stats["unmatched_left"] == 1
    far = write_stereo_bag(tmp_path / "far", frames, fmt="mcap", right_offset_ns=20_000_000)
    src = BagSource(far, BagConfig(tolerance_s=0.005))
    assert list(src) == [] and src.stats == {
        "pairs": 0,
        "unmatched_left": N,
        "unmatched_right": N,
        "skipped": 0,
        "faults": 0,
    }


# -- processing -----------------------------------------------------------------------------------


def _read_poses(bag: Path) -> tuple[list[tuple[int, np.ndarray]], list]:
    poses, status = [], []
    with AnyReader([bag]) as r:
        for conn, _, raw in r.messages():
            msg = r.deserialize(raw, conn.msgtype)
            if conn.topic == POSE_TOPIC:
                from scipy.spatial.transform import Rotation

                q = msg.pose.orientation
                T = np.eye(4)
                T[:3, :3] = Rotation.from_quat([q.x, q.y, q.z, q.w]).as_matrix()
                T[:3, 3] = [msg.pose.position.x, msg.pose.position.y, msg.pose.position.z]
                stamp = msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
                poses.append((stamp, T))
            elif conn.topic == STATUS_TOPIC:
                status.append(msg)
    return poses, status


@pytest.mark.parametrize("key,fmt", [(("ros1", "raw"), "jsonl"), (("mcap", "compressed"), "csv")])
def test_process_bag_plumbing_carries_every_pose_through(tmp_path, bags, key, fmt):
    """I/O only: a stand-in processor returns the truth, which must reach rows and pose bag."""
    cfg = ProcessBagConfig(out_dir=tmp_path, results_format=fmt)
    (report,) = process_bags([bags[key]], truth_processor, cfg, show_progress=False)
    assert report.complete and report.error is None
    assert (report.pairs, report.processed, report.poses) == (N, N, N)
    truth = _truths(str(bags[key]))
    rows = read_rows(report.rows)
    assert [r["stamp_ns"] for r in rows] == sorted(truth)
    for r in rows:
        np.testing.assert_allclose(r["T_cam_pipe"], truth[r["stamp_ns"]]["T_cam_pipe"], atol=1e-12)
        assert r["diagnostics"]["gravity_error"] < 1e-9  # IMU -> cam gravity is exact
    poses, status = _read_poses(Path(report.poses_bag))
    assert Path(report.poses_bag).suffix == (".bag" if key[0] == "ros1" else "")
    assert [t for t, _ in poses] == sorted(truth) and len(status) == N
    for t, T in poses:
        np.testing.assert_allclose(T, truth[t]["T_cam_pipe"], atol=1e-9)
    assert all(s.level == 0 and s.message == "pose" for s in status)
    # calibration from camera_info equals the rendered rig
    from pipevision.calib_files import load_stereo
    from pipevision.sim.render.render_source import RenderSource

    rig = load_stereo(tmp_path / f"{Path(bags[key]).stem}_calib")
    ref = RenderSource(n=0).rig
    np.testing.assert_allclose(rig.left.K, ref.left.K, atol=1e-9)
    np.testing.assert_allclose(rig.T_right_left, ref.T_right_left, atol=1e-9)


def test_interrupted_run_keeps_rows_and_resumes(tmp_path, bags):
    bag = bags[("mcap", "raw")]
    cfg = ProcessBagConfig(out_dir=tmp_path)
    with pytest.raises(KeyboardInterrupt), interrupting(3):
        process_bag(bag, truth_processor, cfg)
    rows_file = tmp_path / "mcap_raw.jsonl"
    assert len(read_rows(rows_file)) == 2
    with rows_file.open("a") as f:
        f.write('{"stamp_ns": 17')  # a torn last line, as a kill mid-write leaves it
    report = process_bag(bag, truth_processor, cfg)
    assert report.complete and (report.processed, report.skipped, report.pairs) == (N - 2, 2, N)
    rows = read_rows(rows_file)
    assert sorted(r["stamp_ns"] for r in rows) == sorted(_truths(str(bag)))
    again = process_bag(bag, truth_processor, cfg)  # complete: skipped as a whole
    assert again.complete and again.processed == 0 and len(read_rows(rows_file)) == N


def test_parallel_workers_process_every_bag(tmp_path, bags):
    chosen = [bags[("ros1", "raw")], bags[("mcap", "raw")]]
    cfg = ProcessBagConfig(out_dir=tmp_path, results_format="csv")
    reports = process_bags(chosen, truth_processor, cfg, workers=2, show_progress=False)
    assert [r.bag for r in reports] == [str(b) for b in chosen]
    assert all(r.complete and r.poses == N for r in reports)


def test_truncated_bag_reports_a_clear_error(tmp_path, bags):
    bag = tmp_path / "cut"
    shutil.copytree(bags[("mcap", "raw")], bag)
    (mcap,) = bag.glob("*.mcap")
    mcap.write_bytes(mcap.read_bytes()[: mcap.stat().st_size // 2])
    cfg = ProcessBagConfig(out_dir=tmp_path / "o")
    with pytest.raises(BagFormatError, match=r"(?s)cut: cannot open the bag.*mcap recover"):
        process_bags([bag], truth_processor, cfg, show_progress=False)  # checked before any runs
    assert not (tmp_path / "o" / "cut.jsonl").exists()
    report = process_bag(bag, truth_processor, cfg)  # one bag on its own: reported
    assert not report.complete and "mcap recover" in report.error and "cannot open" in report.error


def test_corrupt_bag_keeps_rows_done(tmp_path, rendered):
    src, frames = rendered
    bag = make_sample_bag(tmp_path / "db", n=N, fmt="sqlite3", seed=3)
    (db,) = bag.glob("*.db3")
    data = bytearray(db.read_bytes())
    data[int(len(data) * 0.6) : int(len(data) * 0.6) + 20000] = bytes(20000)
    db.write_bytes(bytes(data))
    report = process_bag(bag, truth_processor, ProcessBagConfig(out_dir=tmp_path / "o"))
    assert not report.complete
    assert f"after {report.processed} stereo pairs" in report.error and 0 < report.processed < N
    assert len(read_rows(report.rows)) == report.processed
    assert report.poses == report.processed  # the pose bag holds what was done


def test_missing_topics_name_the_bag_topics(tmp_path, bags):
    with pytest.raises(
        BagFormatError, match=r"(?s)'/cam/left' is not in the bag.*/stereo/left/image_raw"
    ):
        BagSource(bags[("ros1", "raw")], topics={"left": "/cam/left"})
    no_info = write_stereo_bag(tmp_path / "n.bag", [], rig=None, fmt="ros1")
    with pytest.raises(BagFormatError, match=r"holds no messages \(no topics at all\)"):
        BagSource(no_info)


def test_cli_process_bag_end_to_end(tmp_path, bags, capsys):
    from pipevision.cli import main

    code = main(
        [
            "process-bag",
            str(bags[("ros1", "raw")]),
            "--out",
            str(tmp_path),
            "--no-progress",
            "--processor",
            "test_bags:truth_processor",
            "--format",
            "csv",
        ]
    )
    assert code == 0, capsys.readouterr().err
    assert "4 pairs (4 new, 0 resumed), 4 detected, 4 poses" in capsys.readouterr().out
    code = main(
        [
            "process-bag",
            str(tmp_path / "nope.bag"),
            "--out",
            str(tmp_path),
            "--no-progress",
            "--processor",
            "test_bags:truth_processor",
        ]
    )
    from test_bag_inputs import _check_input_exit

    _check_input_exit(code)  # a missing bag is an unusable input, found before any is started
    assert "nope.bag: bag not found" in capsys.readouterr().err


@pytest.mark.parametrize("fmt,image", [("ros1", "raw"), ("mcap", "compressed")])
def test_real_pipeline_round_trip_at_646x482(tmp_path, fmt, image):
    """Rendered frames -> bag -> process-bag with the real Pipeline -> rows match the truth."""
    from pipevision.runs.processor_factory import pipeline_processor

    name = "half.bag" if fmt == "ros1" else "half_mcap"
    bag = make_sample_bag(tmp_path / name, 3, fmt=fmt, image=image, scale=0.5, seed=4)
    report = process_bag(bag, pipeline_processor, ProcessBagConfig(out_dir=tmp_path / "out"))
    assert report.complete and report.detected == 3
    truth = _truths(str(bag))
    rows = read_rows(report.rows)
    ends = 0
    for r in rows:
        t = truth[r["stamp_ns"]]
        u = np.asarray(r["axis_dir"])
        assert np.degrees(np.arccos(min(1.0, abs(u @ t["axis_dir"])))) < 0.5
        w = np.asarray(t["axis_point"]) - r["axis_point"]
        assert np.linalg.norm(w - (w @ u) * u) < 0.01  # true centre within 1 cm of the axis
        if r["end_point"] is not None:
            ends += 1
            err = min(np.linalg.norm(np.subtract(r["end_point"], e)) for e in t["end_points"])
            assert err < 0.03
            assert np.array(r["covariance"]).shape == (6, 6)
    assert ends >= 1
    assert rows[-1]["diagnostics"]["track"]["valid"], "the tracker is on for bags"


@pytest.mark.slow
def test_real_pipeline_round_trip(tmp_path, bags):
    """With the lead's Pipeline: poses from the bag match the renderer's truth (axis, range)."""
    pytest.importorskip("pipevision.vision.pipeline")
    from pipevision.runs.processor_factory import pipeline_processor

    for key in (("ros1", "raw"), ("mcap", "compressed")):
        cfg = ProcessBagConfig(out_dir=tmp_path / key[0])
        report = process_bag(bags[key], pipeline_processor, cfg)
        assert report.complete and report.detected >= N - 1
        truth = _truths(str(bags[key]))
        for r in read_rows(report.rows):
            if not r["detected"]:
                continue
            t = truth[r["stamp_ns"]]
            # 323x241 images: a few degrees, a few per cent of the range
            assert abs(np.dot(r["axis_dir"], t["axis_dir"])) > np.cos(np.deg2rad(6))
            d = np.asarray(r["axis_point"]) - t["axis_point"]
            off = d - np.dot(d, t["axis_dir"]) * np.asarray(t["axis_dir"])
            assert np.linalg.norm(off) < 0.05 * np.linalg.norm(t["axis_point"])


def test_one_pass_signals_match_the_whole_bag_with_slow_signals(tmp_path, rendered):
    """Images and signals are read in one pass; a pair waits for the samples after it."""
    import dataclasses

    from pipevision.io.bags.signals import SignalStream

    src, frames = rendered

    def slow(topic, msg, seq):  # joints every 2nd frame (moving), the IMU every 3rd
        if topic.endswith("joint_states"):
            return None if seq % 2 else dataclasses.replace(msg, position=msg.position + 0.1 * seq)
        if topic.endswith("imu/data") and seq % 3:
            return None
        return msg

    bag = write_stereo_bag(tmp_path / "slow.bag", frames, src.rig, fmt="ros1", tamper=slow)
    source = BagSource(bag, motion=BagMotion(np.eye(3), None))
    cfg = source.config
    stream = SignalStream(
        source.topics, cfg.joint_names, True, source.counts, int(round(cfg.tolerance_s * 1e9)),
        int(cfg.imu_window_s * 1e9),
    )  # fmt: skip
    with open_bag(bag) as reader:  # the whole bag's signals, before any pair
        for message in source._messages(reader, *stream.topics):
            stream.add(*message)
    whole = stream.snapshot()
    got = [(c.args, c()) for c in source.pending()]
    assert len(got) == N
    for (_snapshot, *pair), frame in got:
        ref = source._pair(whole, *pair)
        assert isinstance(frame, StereoFrame) and isinstance(ref, StereoFrame)
        np.testing.assert_array_equal(frame.q_arm, ref.q_arm)
        np.testing.assert_array_equal(frame.gravity_cam, ref.gravity_cam)
    # frame 1 lies between the joint samples of frames 0 and 2: interpolated, not held
    q = [f.q_arm for _, f in got]
    np.testing.assert_allclose(q[1], 0.5 * (q[0] + q[2]), atol=1e-12)
    assert not np.allclose(q[1], q[0])


def test_late_signal_samples_go_in_stamp_order_and_leave_earlier_views_alone():
    """A topic whose stamps go back now and then: the stream keeps its samples sorted as they
    come (as SampledSignal's stable sort of all of them) and every view taken before a late
    sample still holds what it held (a pair's snapshot is immutable)."""
    from pipevision.io.bags.signals import _Growing
    from pipevision.io.bags.stamps import SampledSignal

    rng = np.random.default_rng(3)
    stamps = np.arange(300, dtype=np.int64) * 10
    for i in rng.choice(299, 40, replace=False):  # late by one place, or ties
        stamps[i], stamps[i + 1] = stamps[i + 1], stamps[i] - 10 * rng.integers(0, 2)
    values = np.column_stack([np.arange(300.0), rng.normal(size=300)])
    g, views = _Growing(2), []
    for k in range(300):
        g.append(int(stamps[k]), values[k])
        if k % 23 == 0:
            views.append((k + 1, g.signal()))
    assert not np.all(np.diff(stamps) >= 0)  # the test has late samples
    for n, view in [*views, (300, g.signal())]:
        ref = SampledSignal(stamps[:n], values[:n])
        np.testing.assert_array_equal(view.stamps_ns, ref.stamps_ns)
        np.testing.assert_array_equal(view.values, ref.values)
    np.testing.assert_array_equal(g.sorted_stamps(), np.sort(stamps))


def _odometry_bag(tmp_path, rendered):
    """A ROS 1 bag whose /imu/data holds the vehicle's nav_msgs/Odometry; (bag, T_world_cam)."""
    from scipy.spatial.transform import Rotation

    from pipevision.io.bags.motion import odometry_camera
    from pipevision.robot import RobotModel
    from pipevision.transforms import invert_T

    src, frames = rendered
    T_child_cam = odometry_camera(RobotModel.load().T_vehicle_cam)
    ts = get_typestore(Stores.ROS1_NOETIC)
    T = ts.types
    truth = [src.truths[f.stamp_ns].T_world_cam for f in frames]

    def odometry(topic, msg, seq):  # the IMU's messages replaced by the vehicle's odometry
        if not topic.endswith("imu/data"):
            return msg
        T_odom_child = truth[seq] @ invert_T(T_child_cam)
        x, y, z, w = Rotation.from_matrix(T_odom_child[:3, :3]).as_quat()
        if seq == 1:  # the other hemisphere: the same rotation
            x, y, z, w = -x, -y, -z, -w
        p = T_odom_child[:3, 3]
        pose = T["geometry_msgs/msg/Pose"](
            position=T["geometry_msgs/msg/Point"](x=p[0], y=p[1], z=p[2]),
            orientation=T["geometry_msgs/msg/Quaternion"](x=x, y=y, z=z, w=w),
        )
        cov = np.zeros(36)
        twist = T["geometry_msgs/msg/Twist"](
            linear=T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0),
            angular=T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0),
        )
        return T["nav_msgs/msg/Odometry"](
            header=msg.header,
            child_frame_id="base_link",
            pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=cov),
            twist=T["geometry_msgs/msg/TwistWithCovariance"](twist=twist, covariance=cov),
        )

    R_imu_cam = np.eye(3)
    bag = write_stereo_bag(
        tmp_path / "odom.bag", frames, src.rig, fmt="ros1", R_imu_cam=R_imu_cam, tamper=odometry
    )
    return bag, truth


def test_odometry_gives_each_frame_its_camera_pose(tmp_path, rendered):
    """A nav_msgs/Odometry topic (base_link in odom) becomes StereoFrame.T_world_cam."""
    from pipevision.io.bags.motion import odometry_camera
    from pipevision.robot import RobotModel

    bag, truth = _odometry_bag(tmp_path, rendered)
    T_child_cam = odometry_camera(RobotModel.load().T_vehicle_cam)
    source = BagSource(bag)
    assert source.topics.odom == "/imu/data" and source.topics.imu is None
    assert all(f.T_world_cam is None for f in source)  # not asked for
    source = BagSource(bag, motion=BagMotion(None, T_child_cam), opened=source)
    got = list(source)
    assert len(got) == N
    for f, T_true in zip(got, truth, strict=True):
        np.testing.assert_allclose(f.T_world_cam, T_true, atol=1e-9)


MOTION: list[tuple[int, np.ndarray | None]] = []


def motion_recorder(calib_dir):
    """A processor that keeps each frame's camera pose (for the odometry tests)."""

    def process(frame):
        MOTION.append((frame.stamp_ns, frame.T_world_cam))
        return {"detected": False, "T_cam_pipe": None, "diagnostics": {"failed_stage": "none"}}

    return StandIn(process)


def test_odometry_reaches_process_bag_and_stream(tmp_path, rendered, capsys):
    """Both commands give their processor the camera pose of the bag's Odometry; `--odom`
    names the topic, and a topic the bag does not have is an input error naming it."""
    from pipevision.cli import main

    bag, truth = _odometry_bag(tmp_path, rendered)
    out = tmp_path / "out"
    runs = {
        "process-bag": ["process-bag", str(bag), "--out", str(out), "--no-progress"],
        "stream": ["stream", str(bag), "--calib", str(out / "odom_calib"), "--endpoint",
                   f"ipc://{tmp_path}/o.ipc", "--start-delay", "0"],
    }  # fmt: skip
    for name, argv in runs.items():
        MOTION.clear()
        code = main([*argv, "--odom", "/imu/data", "--processor", "test_bags:motion_recorder"])
        assert code == 0, (name, capsys.readouterr().err)
        assert len(MOTION) == N, name
        for (_, T), T_true in zip(MOTION, truth, strict=True):
            np.testing.assert_allclose(T, T_true, atol=1e-9)
    code = main([*runs["process-bag"], "--no-resume", "--odom", "/nav/odom"])
    err = capsys.readouterr().err
    assert code == 3 and "/nav/odom" in err and "Traceback" not in err, err


def test_bag_names_as_a_user_writes_them(tmp_path):
    """`out/sample.mcap` is the ROS 2 folder out/sample (not sample.mcap/sample.mcap.mcap); a
    ROS 1 bag gets .bag; a missing parent folder is made; a mismatched suffix is refused."""
    from pipevision.errors import BagFormatError
    from pipevision.io.bags.writer import bag_target

    assert bag_target(tmp_path / "new" / "sample.mcap", "mcap") == tmp_path / "new" / "sample"
    assert (tmp_path / "new").is_dir()
    assert bag_target(tmp_path / "s.db3", "sqlite3") == tmp_path / "s"
    assert bag_target(tmp_path / "s2", "mcap") == tmp_path / "s2"
    assert bag_target(tmp_path / "r", "ros1") == tmp_path / "r.bag"
    assert bag_target(tmp_path / "r.bag", "ros1") == tmp_path / "r.bag"
    with pytest.raises(BagFormatError, match=r"a \.mcap name for a ros1 bag.*--fmt mcap"):
        bag_target(tmp_path / "x.mcap", "ros1")
    with pytest.raises(BagFormatError, match=r"a \.bag name for a mcap bag.*--fmt ros1"):
        bag_target(tmp_path / "x.bag", "mcap")
    (tmp_path / "taken.bag").write_text("")
    with pytest.raises(BagFormatError, match="exists"):
        bag_target(tmp_path / "taken.bag", "ros1")


def test_sample_bag_written_where_asked(tmp_path):
    from pipevision.runs.bag_outputs import bag_name
    from pipevision.sim.render.render_source import make_sample_bag

    bag = make_sample_bag(tmp_path / "out" / "sample.mcap", 1, scale=0.1)
    assert bag == tmp_path / "out" / "sample" and (bag / "sample.mcap").is_file()
    assert bag_name(bag) == "sample"
