"""Bags a user brings: stereo-only recordings, third-party bags, and pairs with faults inside."""

from __future__ import annotations

import dataclasses
import inspect
import json
from pathlib import Path

import numpy as np
import pytest
from conftest import REPO, SHARED_DATA, needs_shared, require_shared
from rosbags.highlevel import AnyReader
from stand_ins import StandIn

from pipevision.cli.bags import format_reports
from pipevision.errors import EXIT_INPUT, BagFormatError
from pipevision.io.bags.source import BagSource
from pipevision.io.bags.writer import POSE_TOPIC, STATUS_TOPIC, truth_path
from pipevision.io.results import read_rows
from pipevision.runs.process_bag import ProcessBagConfig, process_bag, process_bags
from pipevision.sim.render.render_source import make_sample_bag
from pipevision.vision.frame import StereoFrame

N = 3
REAL = SHARED_DATA / "real_bags"


def _truths(bag: str | Path) -> dict[int, dict]:
    lines = truth_path(bag).read_text().splitlines()
    return {int(d["stamp_ns"]): d for d in map(json.loads, lines)}


def stereo_truth_processor(calib_dir: Path):
    """Answers with the renderer's truth of the frame's stamp; records what came with it."""
    cache: dict[str, dict[int, dict]] = {}

    def process(frame: StereoFrame) -> dict:
        truth = cache.setdefault(frame.source, _truths(frame.source))[frame.stamp_ns]
        return {
            "detected": True,
            "axis_point": truth["axis_point"],
            "axis_dir": truth["axis_dir"],
            "end_point": truth["end_points"][0],
            "T_cam_pipe": truth["T_cam_pipe"],
            "radius": truth["radius"],
            "diagnostics": {
                "has_gravity": frame.gravity_cam is not None,
                "has_joints": frame.q_arm is not None,
                "mean_bgr": float(frame.left.mean()),
            },
        }

    return StandIn(process)


def _no_signals(topic: str, msg, seq: int):
    """A stereo driver's recording: images and camera_info only."""
    return None if topic in ("/joint_states", "/imu/data") else msg


def _cli(argv: list[str], capsys) -> tuple[int, str]:
    from pipevision.cli import main

    code = main(argv)
    return code, capsys.readouterr().err


def _check_input_exit(code: int) -> None:
    """Exit 3 (an unusable input); 1 while the CLI still exits 1 for every PipevisionError."""
    from pipevision.cli import main

    maps_codes = "exit_code" in inspect.getsource(main)
    assert code == EXIT_INPUT or (code == 1 and not maps_codes), code


def _poses(bag: Path) -> list[tuple[int, np.ndarray]]:
    from scipy.spatial.transform import Rotation

    out = []
    with AnyReader([bag]) as r:
        for conn, _, raw in r.messages([c for c in r.connections if c.topic == POSE_TOPIC]):
            msg = r.deserialize(raw, conn.msgtype)
            q, p = msg.pose.orientation, msg.pose.position
            T = np.eye(4)
            T[:3, :3] = Rotation.from_quat([q.x, q.y, q.z, q.w]).as_matrix()
            T[:3, 3] = [p.x, p.y, p.z]
            out.append((msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec, T))
    return out


@pytest.fixture(scope="module")
def stereo_only(tmp_path_factory):
    """The same rendered pairs as a ROS 1 and a ROS 2 sqlite3 bag of images + camera_info."""
    root = tmp_path_factory.mktemp("stereo_only")
    return {
        fmt: make_sample_bag(
            root / ("s.bag" if fmt == "ros1" else "s_db"), N, fmt=fmt, seed=5, tamper=_no_signals
        )
        for fmt in ("ros1", "sqlite3")
    }


# -- stereo-only bags ------------------------------------------------------------------------


@pytest.mark.parametrize("fmt", ["ros1", "sqlite3"])
def test_stereo_only_bag_round_trip(tmp_path, stereo_only, fmt):
    """Write with rosbags, process, read rows and pose bag back: they equal the rendered truth."""
    bag = stereo_only[fmt]
    src = BagSource(bag)
    assert (src.topics.joints, src.topics.imu) == (None, None)
    assert set(src.types) == {
        f"/stereo/{s}/{t}" for s in ("left", "right") for t in ("image_raw", "camera_info")
    }
    frames = list(src)
    assert [f.seq for f in frames] == list(range(N)) and src.stats["faults"] == 0
    assert all(f.q_arm is None and f.gravity_cam is None for f in frames)
    truth = _truths(bag)
    cfg = ProcessBagConfig(out_dir=tmp_path / "out")
    (report,) = process_bags([bag], stereo_truth_processor, cfg, show_progress=False)
    assert report.complete and (report.pairs, report.processed, report.poses) == (N, N, N)
    rows = read_rows(report.rows)
    assert [r["stamp_ns"] for r in rows] == sorted(truth)
    for r in rows:
        np.testing.assert_allclose(r["T_cam_pipe"], truth[r["stamp_ns"]]["T_cam_pipe"], atol=1e-12)
        assert r["diagnostics"]["has_gravity"] is False and r["diagnostics"]["has_joints"] is False
        assert r["calib_sha256"] == report.calib_sha256
    poses = _poses(Path(report.poses_bag))
    assert [t for t, _ in poses] == sorted(truth)
    for t, T in poses:
        np.testing.assert_allclose(T, truth[t]["T_cam_pipe"], atol=1e-9)


def test_stereo_only_bag_through_the_cli(tmp_path, stereo_only, capsys):
    bag = stereo_only["ros1"]
    argv = ["process-bag", str(bag), "--out", str(tmp_path), "--no-progress",
            "--processor", "test_bag_inputs:stereo_truth_processor"]  # fmt: skip
    code, err = _cli(argv, capsys)
    assert code == 0, err
    code, err = _cli(
        ["stream", str(bag), "--calib", str(tmp_path / "s_calib"), "--endpoint",
         f"ipc://{tmp_path}/s.ipc", "--start-delay", "0",
         "--processor", "test_bag_inputs:stereo_truth_processor"], capsys)  # fmt: skip
    assert code == 0, err
    assert "linear_acceleration" not in err
    # stream, like process-bag, takes the bag's own camera_info when --calib is left out
    code, err = _cli(
        ["stream", str(bag), "--endpoint", f"ipc://{tmp_path}/s2.ipc", "--start-delay", "0",
         "--processor", "test_bag_inputs:stereo_truth_processor"], capsys)  # fmt: skip
    assert code == 0, err


def test_rows_in_the_other_format_are_refused_on_resume_and_cleaned_without(
    tmp_path, stereo_only, capsys
):
    """A folder never holds a bag's rows in two formats (issue 28: the jsonl/csv mixed state)."""
    bag = stereo_only["ros1"]
    argv = ["process-bag", str(bag), "--out", str(tmp_path), "--no-progress",
            "--processor", "test_bag_inputs:stereo_truth_processor"]  # fmt: skip
    code, err = _cli(argv, capsys)
    assert code == 0, err
    before = (tmp_path / "s.jsonl").read_bytes()
    code, err = _cli([*argv, "--format", "csv"], capsys)
    assert code == 2 and "wrote its rows as jsonl (s.jsonl); pass --format jsonl" in err
    assert (tmp_path / "s.jsonl").read_bytes() == before and not (tmp_path / "s.csv").exists()
    code, err = _cli([*argv, "--format", "csv", "--no-resume"], capsys)
    assert code == 0, err
    assert (tmp_path / "s.csv").is_file() and not (tmp_path / "s.jsonl").exists()


# -- third-party bags ------------------------------------------------------------------------

REAL_CASES = {
    "example.bag": ("no camera images", "/turtle1/pose"),
    "example-bz2.bag": ("no camera images", "/turtle1/cmd_vel"),
    "example-lz4.bag": ("no camera images", "turtlesim/msg/Pose"),
    "example-unsorted-chunks.bag": ("no camera images", "std_msgs/msg/String"),
    "no-messages.bag": ("holds no messages", "record the stereo cameras"),
    "empty-file.bag": ("empty file (0 bytes)", "record again"),
}


@needs_shared(REAL)
@pytest.mark.parametrize("name", sorted(REAL_CASES))
def test_real_third_party_bags_give_a_clear_message(tmp_path, capsys, name):
    bag = require_shared(REAL / name)
    words = REAL_CASES[name]
    code, err = _cli(
        ["process-bag", str(bag), "--out", str(tmp_path / "o"), "--no-progress"], capsys
    )
    _check_input_exit(code)
    assert str(bag) in err and all(w in err for w in words), err
    assert "Traceback" not in err and not (tmp_path / "o" / f"{bag.stem}.jsonl").exists()
    code, err = _cli(
        ["stream", str(bag), "--calib", str(REPO / "calib" / "sim"), "--endpoint",
         f"ipc://{tmp_path}/r.ipc", "--start-delay", "0"], capsys)  # fmt: skip
    _check_input_exit(code)
    assert str(bag) in err and all(w in err for w in words), err


@needs_shared(REAL)
def test_several_bad_bags_are_named_together(tmp_path, stereo_only):
    bad = [require_shared(REAL / "empty-file.bag"), REAL / "no-messages.bag"]
    cfg = ProcessBagConfig(out_dir=tmp_path)
    with pytest.raises(
        BagFormatError, match=r"(?s)2 of 3 bags cannot be processed.*empty.*no messages"
    ):
        process_bags([stereo_only["ros1"], *bad], stereo_truth_processor, cfg, show_progress=False)
    assert not list(tmp_path.glob("*.jsonl"))  # none was started


# -- faults inside a bag ---------------------------------------------------------------------

FAULTS = {  # seq -> (what is wrong, topic named in the reason)
    1: ("joints", "/joint_states"),
    2: ("image", "/stereo/right/image_raw"),
    3: ("camera_info", "/stereo/left/camera_info"),
    4: ("image_size", "/stereo/left/image_raw"),
    5: ("imu", "/imu/data"),
}


def _faulty(topic: str, msg, seq: int):
    kind = FAULTS.get(seq, ("",))[0]
    if kind == "joints" and topic == "/joint_states":
        position = np.array(msg.position, float)
        position[2] = np.nan
        return dataclasses.replace(msg, position=position)
    if kind == "image" and topic == "/stereo/right/image_raw":
        return dataclasses.replace(msg, data=msg.data[: msg.data.size // 3])
    if kind == "camera_info" and topic == "/stereo/left/camera_info":
        return None
    if kind == "image_size" and topic.endswith("image_raw"):
        h, w = msg.height // 2, msg.width // 2
        img = np.asarray(msg.data).reshape(msg.height, msg.width, 3)[:h, :w]
        return dataclasses.replace(msg, height=h, width=w, step=3 * w, data=img.reshape(-1).copy())
    if kind == "imu" and topic == "/imu/data":
        a = msg.linear_acceleration
        return dataclasses.replace(msg, linear_acceleration=dataclasses.replace(a, y=np.nan))
    return msg


@pytest.fixture(scope="module")
def faulty_bag(tmp_path_factory):
    return make_sample_bag(
        tmp_path_factory.mktemp("faulty") / "f.bag", 7, fmt="ros1", seed=2, tamper=_faulty
    )


def test_faulty_pairs_are_skipped_with_their_reason(tmp_path, faulty_bag):
    cfg = ProcessBagConfig(out_dir=tmp_path)
    report = process_bag(faulty_bag, stereo_truth_processor, cfg)
    assert report.complete and report.error is None
    assert (report.pairs, report.processed, report.faults, report.detected) == (7, 7, 5, 2)
    rows = {r["seq"]: r for r in read_rows(report.rows)}
    assert sorted(rows) == list(range(7))
    for seq, (kind, topic) in FAULTS.items():
        row = rows[seq]
        diag = row["diagnostics"]
        assert row["detected"] is False and row["T_cam_pipe"] is None
        assert diag["fault"]["kind"] == kind and diag["fault"]["topic"] == topic
        assert topic in diag["reason"] and f"{row['stamp_ns']} ns" in diag["reason"], diag
    assert "arm_joint_3" in rows[1]["diagnostics"]["reason"]
    assert "data bytes" in rows[2]["diagnostics"]["reason"]
    assert "of the /stereo/left/image_raw image" in rows[3]["diagnostics"]["reason"]
    assert "161x120, the calibration is for 323x241" in rows[4]["diagnostics"]["reason"]
    assert "linear_acceleration" in rows[5]["diagnostics"]["reason"]
    assert rows[0]["detected"] and rows[6]["detected"]
    text = format_reports([report])
    assert "5 faults" in text and "5 pairs skipped" in text and "arm_joint_3" in text
    with AnyReader([Path(report.poses_bag)]) as r:
        conns = [c for c in r.connections if c.topic == STATUS_TOPIC]
        levels = [r.deserialize(raw, c.msgtype).level for c, _, raw in r.messages(conns)]
    assert levels == [0, 2, 2, 2, 2, 2, 0]


def test_resume_does_not_stop_at_a_faulty_pair_again(tmp_path, faulty_bag):
    import test_bags

    cfg = ProcessBagConfig(out_dir=tmp_path)
    with pytest.raises(KeyboardInterrupt), test_bags.interrupting(2):  # after pair 0 and 1
        process_bag(faulty_bag, test_bags.truth_processor, cfg)
    assert [r["seq"] for r in read_rows(tmp_path / "f.jsonl")] == [0, 1, 2, 3, 4, 5]
    report = process_bag(faulty_bag, test_bags.truth_processor, cfg)
    assert report.complete and (report.processed, report.skipped, report.faults) == (1, 6, 5)
    assert sorted(r["seq"] for r in read_rows(report.rows)) == list(range(7))


def test_stream_sources_that_are_not_bags_yet(tmp_path):
    from pipevision.runs.stream_run import open_source

    with pytest.raises(BagFormatError, match=r"nope\.bag: bag not found"):
        open_source(tmp_path / "nope.bag")
    folder = tmp_path / "r2"
    folder.mkdir()
    (folder / "r2_0.mcap").write_bytes(b"")
    with pytest.raises(BagFormatError, match=r"without metadata\.yaml.*ros2 bag reindex"):
        open_source(folder)


def test_wrong_settings_and_outputs_are_named(tmp_path, stereo_only):
    from pipevision.errors import OutputError, UsageError
    from pipevision.io.bags.source import BagConfig

    for bad in (-0.005, float("nan"), float("inf")):
        with pytest.raises(UsageError, match=r"BagConfig\.tolerance_s \(--tolerance-ms / 1000\)"):
            BagConfig(tolerance_s=bad)
    with pytest.raises(UsageError, match="max_pending"):
        BagConfig(max_pending=0)
    (tmp_path / "file").write_text("")
    cfg = ProcessBagConfig(out_dir=tmp_path / "file")
    with pytest.raises(OutputError, match=r"--out .*file is a file"):
        process_bags([stereo_only["ros1"]], stereo_truth_processor, cfg, show_progress=False)


@pytest.mark.slow
def test_sample_bags_longer_than_the_truth_cache(tmp_path):
    bag = make_sample_bag(tmp_path / "long.bag", 65, fmt="ros1", scale=0.1)
    assert len(_truths(bag)) == 65 and len(BagSource(bag)) == 65


@pytest.mark.slow
def test_stereo_only_bag_with_the_real_pipeline(tmp_path):
    """No joints, no IMU: the axis is found (no arm mask), the pose is not (no roll)."""
    from pipevision.runs.processor_factory import pipeline_processor

    bag = make_sample_bag(
        tmp_path / "so_db", 3, fmt="sqlite3", seed=4, scale=0.5, tamper=_no_signals
    )
    report = process_bag(bag, pipeline_processor, ProcessBagConfig(out_dir=tmp_path / "out"))
    assert report.complete and (report.detected, report.poses) == (3, 0)
    truth = _truths(bag)
    for r in read_rows(report.rows):
        u, t = np.asarray(r["axis_dir"]), truth[r["stamp_ns"]]
        assert np.degrees(np.arccos(min(1.0, abs(u @ t["axis_dir"])))) < 0.5
        assert r["T_cam_pipe"] is None and r["calib_sha256"] == report.calib_sha256


def test_stream_max_frames_must_be_positive():
    from pipevision.errors import UsageError
    from pipevision.io.sources import ListSource
    from pipevision.runs.stream_run import run_stream

    def never(frame):
        raise AssertionError("no frame may be processed")

    for bad in (0, -1):
        with pytest.raises(UsageError, match=r"--max-frames: expected an integer >= 1"):
            run_stream(ListSource([]), StandIn(never), None, max_frames=bad)  # type: ignore[arg-type]


def test_camera_info_stamped_late_or_latched_is_not_missing(tmp_path):
    """A driver that stamps camera_info on receipt (20 ms late), or records it once: no fault."""

    def late(topic, msg, seq):
        if topic.endswith("camera_info"):
            stamp = dataclasses.replace(
                msg.header.stamp, nanosec=msg.header.stamp.nanosec + 20_000_000
            )
            return dataclasses.replace(msg, header=dataclasses.replace(msg.header, stamp=stamp))
        return msg

    def once(topic, msg, seq):
        return None if topic.endswith("camera_info") and seq > 0 else msg

    for name, tamper in (("late", late), ("once", once)):
        bag = make_sample_bag(tmp_path / f"{name}.bag", 4, fmt="ros1", seed=1, tamper=tamper)
        src = BagSource(bag)
        assert len(list(src)) == 4 and src.faults == [], name


def test_joint_states_with_too_few_positions_or_other_joints(tmp_path):
    """7 names with no positions (some drivers) is a fault; another robot part's is no sample."""

    def empty(topic, msg, seq):
        if topic == "/joint_states" and seq == 0:
            return dataclasses.replace(msg, position=np.zeros(0))
        if topic == "/joint_states" and seq == 2:
            return dataclasses.replace(msg, name=["gripper"], position=np.zeros(1))
        return msg

    bag = make_sample_bag(tmp_path / "js.bag", 4, fmt="ros1", seed=1, tamper=empty)
    src = BagSource(bag)
    frames = list(src)
    (fault,) = src.faults
    assert fault.seq == 0 and "0 position values for 7 names" in fault.reason
    assert [f.seq for f in frames] == [1, 2, 3]
    q1, q2, q3 = (f.q_arm for f in frames)
    np.testing.assert_allclose(q2, (q1 + q3) / 2, atol=1e-12)  # between the samples around it


def test_a_bag_that_gave_nothing_useful_is_not_ok():
    """A calibration for other images skips every pair: [FAILED ...] and exit 1, not [ok]."""
    from pipevision.cli.bags import nothing_useful
    from pipevision.runs.process_bag import BagReport

    why = "161x120, the calibration is for 323x241"
    every = BagReport("b.bag", "b.jsonl", None, pairs=3, processed=3, faults=3, first_fault=why,
                      complete=True)  # fmt: skip
    some = BagReport("b.bag", "b.jsonl", None, pairs=3, processed=3, faults=2, detected=1,
                     complete=True)  # fmt: skip
    empty = BagReport("b.bag", "b.jsonl", None, complete=True)
    assert "all 3 pairs skipped for a fault" in (nothing_useful(every) or "")
    assert nothing_useful(some) is None
    assert nothing_useful(empty) == "no stereo pair in the bag"
    text = format_reports([every, some])
    assert f"[FAILED: all 3 pairs skipped for a fault, the first: {why}" in text
    assert text.splitlines()[2].endswith("[ok]")  # after the first bag and its fault line
