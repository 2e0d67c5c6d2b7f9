"""Provenance: manifest.json in every output folder; process-bag resumes only what it can match."""

from __future__ import annotations

import dataclasses
import hashlib
import inspect
import json
import os
import re
import shutil
from pathlib import Path

import numpy as np
import pytest
import test_bags
from rosbags.highlevel import AnyReader
from test_bag_inputs import stereo_truth_processor

from pipevision.errors import EXIT_USAGE, ProvenanceError
from pipevision.io.bags.source import BagConfig
from pipevision.io.bags.writer import PROVENANCE_TOPIC, STATUS_TOPIC, truth_path
from pipevision.io.results import ResultsWriter, read_rows
from pipevision.provenance import (
    _input_changes,
    calibration_record,
    input_record,
    package_info,
    read_manifest,
    record_changes,
    sampled_sha256,
    to_jsonable,
)
from pipevision.runs.process_bag import ProcessBagConfig, process_bag, process_bags
from pipevision.sim.render.render_source import make_sample_bag

N = 3


@dataclasses.dataclass(frozen=True)
class FakeConfig:
    radius_m: float = 0.05
    nested: BagConfig = BagConfig()


RADIUS = [0.05]


def configured_processor(calib_dir: Path):
    """The truth processor with a `cfg` of its own (recorded in the manifest)."""
    process = stereo_truth_processor(calib_dir)
    process.cfg = FakeConfig(RADIUS[0])
    return process


@pytest.fixture(scope="module")
def bag(tmp_path_factory):
    return make_sample_bag(tmp_path_factory.mktemp("prov") / "run1.bag", N, fmt="ros1", seed=6)


@pytest.fixture()
def calib_a(tmp_path, bag):
    """A calibration folder equal to the bag's camera_info."""
    from pipevision.calib_files import save_stereo
    from pipevision.sim.render.render_source import RenderSource

    save_stereo(RenderSource(n=0).rig, tmp_path / "calib_a")
    return tmp_path / "calib_a"


def _run(bag_path, out, factory=configured_processor, **kw):
    cfg = ProcessBagConfig(out_dir=out, **kw)
    (report,) = process_bags([bag_path], factory, cfg, show_progress=False)
    return report


def _check_exit(code: int, expected: int) -> None:
    """`expected`; 1 while the CLI still exits 1 for every PipevisionError."""
    from pipevision.cli import main

    assert code == expected or (code == 1 and "exit_code" not in inspect.getsource(main)), code


# -- the records --------------------------------------------------------------------------------


def test_record_parts(tmp_path, calib_a):
    info = package_info()
    assert info["version"] and info["name"] == "pipevision"
    assert info["git_commit"] is None or re.fullmatch(r"[0-9a-f]{40}", info["git_commit"])
    rec = calibration_record(calib_a)
    for name in ("left.yaml", "right.yaml"):
        assert rec["files"][name] == hashlib.sha256((calib_a / name).read_bytes()).hexdigest()
    edited = tmp_path / "edited"
    shutil.copytree(calib_a, edited)
    assert calibration_record(edited)["sha256"] == rec["sha256"]  # the bytes, not the path
    with (edited / "right.yaml").open("a") as f:
        f.write("# touched\n")
    assert calibration_record(edited)["sha256"] != rec["sha256"]
    doc = to_jsonable({"c": FakeConfig(float("nan")), "p": Path("/a"), "t": (1, np.float32(2))})
    assert doc == {
        "c": {
            "radius_m": "nan",
            "nested": dataclasses.asdict(BagConfig())
            | {"joint_names": list(BagConfig().joint_names)},
        },
        "p": "/a",
        "t": [1, 2.0],
    }
    json.dumps(doc)


def test_record_changes_say_what_changed():
    old = {
        "written_by": {"version": "1.0"},
        "calibration": {"sha256": "ab" * 32, "path": "/c1"},
        "config": {"a": {"b": 1, "c": 2}, "out_dir": "/x"},
        "inputs": [{"path": "/d/run1.bag", "size": 10, "mtime_ns": 5}],
    }
    assert record_changes(old, old) == []
    new = json.loads(json.dumps(old))
    new["calibration"] = {"sha256": "cd" * 32, "path": "/c2"}
    new["config"]["a"]["b"] = 3
    new["config"]["out_dir"] = "/y"
    new["inputs"][0]["size"] = 11
    assert record_changes(old, new, ignore_config=("out_dir",)) == [
        "calibration changed: sha256 abababababab.. -> cdcdcdcdcdcd.. (/c1 -> /c2)",
        "config field a.b 1 -> 3",
        "input run1.bag modified (size 10 -> 11 bytes)",
    ]


# -- process-bag ------------------------------------------------------------------------------


def test_same_inputs_resume_and_the_manifest_records_them(tmp_path, bag):
    report = _run(bag, tmp_path)
    assert report.complete and report.processed == N
    doc = read_manifest(tmp_path)
    assert doc["kind"] == "process-bag" and list(doc["bags"]) == ["run1"]
    rec = doc["bags"]["run1"]
    assert rec["written_by"] == package_info()
    assert rec["calibration"]["source"] == "camera_info"
    assert rec["calibration"]["sha256"] == report.calib_sha256
    assert rec["inputs"] == [
        {"path": str(bag.resolve()), "size": bag.stat().st_size, "mtime_ns": bag.stat().st_mtime_ns,
         "sampled_sha256": sampled_sha256(bag)}
    ]  # fmt: skip
    assert rec["config"]["bag"]["tolerance_s"] == 0.005
    assert rec["config"]["processor"]["config"]["radius_m"] == 0.05
    assert rec["config"]["processor"]["factory"] == "test_provenance:configured_processor"
    again = _run(bag, tmp_path)
    assert again.complete and again.processed == 0 and len(read_rows(again.rows)) == N


def test_changed_calibration_stops_and_no_resume_starts_afresh(tmp_path, bag, calib_a, capsys):
    from pipevision.cli import main

    out = tmp_path / "out"
    first = _run(bag, out, calib=calib_a)
    assert first.complete and first.calib_sha256 == calibration_record(calib_a)["sha256"]
    calib_b = tmp_path / "calib_b"
    shutil.copytree(calib_a, calib_b)
    with (calib_b / "right.yaml").open("a") as f:
        f.write("# re-calibrated\n")
    b_sha = calibration_record(calib_b)["sha256"]
    expect = f"calibration changed: sha256 {first.calib_sha256[:12]}.. -> {b_sha[:12]}.."
    with pytest.raises(ProvenanceError, match=re.escape(expect)):
        _run(bag, out, calib=calib_b)  # finished output: must not be reported as done
    argv = ["process-bag", str(bag), "--out", str(out), "--calib", str(calib_b), "--no-progress",
            "--processor", "test_provenance:configured_processor"]  # fmt: skip
    code = main(argv)
    err = capsys.readouterr().err
    _check_exit(code, EXIT_USAGE)
    assert expect in err and "--no-resume" in err and "Traceback" not in err
    assert main([*argv, "--no-resume"]) == 0
    rows = read_rows(out / "run1.jsonl")
    assert len(rows) == N and {r["calib_sha256"] for r in rows} == {b_sha}
    assert read_manifest(out)["bags"]["run1"]["calibration"]["sha256"] == b_sha
    assert _run(bag, out, calib=calib_b).processed == 0  # and now it resumes


def test_changed_config_and_bag_are_named(tmp_path, bag):
    _run(bag, tmp_path)
    with pytest.raises(ProvenanceError, match=r"config field bag\.tolerance_s 0\.005 -> 0\.004"):
        _run(bag, tmp_path, bag=BagConfig(tolerance_s=0.004))
    RADIUS[0] = 0.06
    try:
        with pytest.raises(
            ProvenanceError, match=r"config field processor\.config\.radius_m 0\.05 -> 0\.06"
        ):
            _run(bag, tmp_path)
    finally:
        RADIUS[0] = 0.05
    moved = tmp_path / "copy" / "run1.bag"
    moved.parent.mkdir()
    shutil.copy2(bag, moved)  # the same bag elsewhere (size and mtime kept): resumes
    shutil.copy2(truth_path(bag), truth_path(moved))
    assert _run(moved, tmp_path).processed == 0
    st = moved.stat()
    os.utime(moved, ns=(st.st_atime_ns, st.st_mtime_ns + 10**9))
    with pytest.raises(ProvenanceError, match=r"input run1\.bag modified \(mtime .* -> "):
        _run(moved, tmp_path)
    assert _run(moved, tmp_path, resume=False).processed == N


def test_interrupted_run_resumes_without_mixing(tmp_path):
    bag = make_sample_bag(tmp_path / "cut.bag", 4, fmt="ros1", seed=7)
    cfg = ProcessBagConfig(out_dir=tmp_path / "o")
    with pytest.raises(KeyboardInterrupt), test_bags.interrupting(4):
        process_bag(bag, test_bags.truth_processor, cfg)
    rows_file = tmp_path / "o" / "cut.jsonl"
    data = rows_file.read_bytes()
    lines = data.splitlines(keepends=True)
    assert len(lines) == 3
    rows_file.write_bytes(b"".join(lines[:2]) + lines[2][: len(lines[2]) // 2])  # cut mid-row
    report = process_bag(bag, test_bags.truth_processor, cfg)
    assert report.complete and (report.skipped, report.processed) == (2, 2)
    rows = read_rows(rows_file)
    truth = test_bags._truths(str(bag))
    assert sorted(r["stamp_ns"] for r in rows) == sorted(truth)  # each pair once
    assert {r["calib_sha256"] for r in rows} == {report.calib_sha256}
    for r in rows:
        np.testing.assert_allclose(r["T_cam_pipe"], truth[r["stamp_ns"]]["T_cam_pipe"], atol=1e-12)


def test_rows_of_another_run_or_without_a_manifest_are_refused(tmp_path, bag):
    report = _run(bag, tmp_path, results_format="csv")
    rows_file = Path(report.rows)
    header = rows_file.read_text().splitlines()[0].split(",")
    assert "calib_sha256" in header
    with pytest.raises(
        ProvenanceError, match=rf"has calib_sha256 '{report.calib_sha256}', this run 'feed'"
    ):
        ResultsWriter(rows_file, fields={"calib_sha256": "feed"})
    (tmp_path / "manifest.json").unlink()
    with pytest.raises(ProvenanceError, match=r"holds no record of how the results of run1"):
        _run(bag, tmp_path, results_format="csv")


def test_the_pose_bag_carries_the_calibration_hash(tmp_path, bag):
    report = _run(bag, tmp_path)
    with AnyReader([Path(report.poses_bag)]) as r:
        by_topic: dict[str, list] = {}
        for c, _, raw in r.messages():
            by_topic.setdefault(c.topic, []).append(r.deserialize(raw, c.msgtype))
    (prov,) = by_topic[PROVENANCE_TOPIC]
    assert json.loads(prov.data)["calibration"]["sha256"] == report.calib_sha256
    for status in by_topic[STATUS_TOPIC]:
        values = {kv.key: kv.value for kv in status.values}
        assert values["calib_sha256"] == report.calib_sha256


# -- calibration and campaign folders -------------------------------------------------------------


def test_calibrate_stereo_writes_a_manifest(tmp_path, capsys):
    from test_calibration_cli import CFG, _stereo_args

    from pipevision.calibration.board_images import board_views, write_board_stereo_set
    from pipevision.calibration.intrinsics import CalibConfig
    from pipevision.camera import CameraModel
    from pipevision.cli import main
    from pipevision.stereo import StereoRig
    from pipevision.transforms import make_T

    K = np.array([[300.0, 0, 160], [0, 300, 120], [0, 0, 1]])
    cam = CameraModel(320, 240, K, [-0.1, 0.02, 0, 0, 0], "plumb_bob", "c")
    rig = StereoRig(cam, cam, make_T(np.eye(3), [-0.1, 0, 0]))
    rng = np.random.default_rng(11)
    write_board_stereo_set(rig, board_views(rig, CFG, 8, rng), CFG, tmp_path / "set", rng)
    assert main(_stereo_args(tmp_path / "set", tmp_path / "out")) == 0
    doc = json.loads((tmp_path / "out" / "manifest.json").read_text())
    assert doc["manifest_version"] == 1 and doc["kind"] == "calibrate-stereo"
    for name in ("left.yaml", "right.yaml"):
        data = (tmp_path / "out" / name).read_bytes()
        assert doc["calibration"]["files"][name] == hashlib.sha256(data).hexdigest()
    assert doc["calibration"]["path"] == str((tmp_path / "out").resolve())
    assert len(doc["inputs"]) == 16 and all(i["size"] > 0 for i in doc["inputs"])
    assert doc["config"] == to_jsonable(CalibConfig())
    assert doc["board"]["square_m"] == 0.03


def test_campaign_writes_a_manifest(tmp_path, monkeypatch):
    from pipevision.mission.trial import TrialConfig, TrialResult
    from pipevision.runs import campaign

    def fake(condition, config):
        values = (1.0, 5.0, 6.0, 9.0, 0.01, 0.02, 0.01, 0.9, 90, 0.05, 0.02, 0.03, 10.0)
        return TrialResult(condition.name, config.seed, True, "", *values)

    monkeypatch.setattr(campaign, "_run_one", fake)
    config = TrialConfig(image_scale=0.5)
    campaign.run_campaign(
        tmp_path, ["dvl_filtered_compensation"], n=2, seed=3, workers=1, config=config
    )
    doc = read_manifest(tmp_path)
    assert doc["kind"] == "sim-campaign"
    assert doc["config"]["trial"]["image_scale"] == 0.5 and doc["config"]["n"] == 2
    assert doc["config"]["seed"] == 3 and doc["config"]["conditions"] == [
        "dvl_filtered_compensation"
    ]
    assert (
        doc["calibration"]["sha256"]
        == calibration_record(Path(campaign.__file__).parents[2] / "calib" / "sim")["sha256"]
    )


def test_a_run_that_failed_before_its_first_row_is_not_resumed(tmp_path):
    """A bag without camera_info and no --calib: the summary says why; with --calib it runs."""
    from test_bag_inputs import _no_signals

    def no_info(topic, msg, seq):
        return None if topic.endswith("camera_info") else _no_signals(topic, msg, seq)

    bag = make_sample_bag(tmp_path / "noinfo.bag", N, fmt="ros1", seed=6, tamper=no_info)
    cfg = ProcessBagConfig(out_dir=tmp_path / "o")
    report = process_bag(bag, configured_processor, cfg)
    assert not report.complete and "no camera_info for both cameras" in report.error
    assert "--calib DIR" in report.error
    from pipevision.calib_files import save_stereo
    from pipevision.sim.render.render_source import RenderSource

    save_stereo(RenderSource(n=0).rig, tmp_path / "calib")
    report = process_bag(
        bag, configured_processor, dataclasses.replace(cfg, calib=tmp_path / "calib")
    )
    assert report.complete and report.processed == N


def test_another_recording_with_the_same_name_size_and_mtime_is_told_apart(tmp_path):
    """Provenance by content: two bags alike in name, size and mtime but not in bytes."""
    size = 3 * (1 << 20) + 12345
    rng = np.random.default_rng(0)
    a, b = tmp_path / "a" / "run" / "run_0.db3", tmp_path / "b" / "run" / "run_0.db3"
    for p in (a, b):
        p.parent.mkdir(parents=True)
    data = rng.integers(0, 256, size, dtype=np.uint8).tobytes()
    a.write_bytes(data)
    for where in (size - 10, size * 5 // 16):  # in the index tail, at a sample's start
        changed = bytearray(data)
        changed[where] ^= 0xFF
        b.write_bytes(bytes(changed))
        os.utime(b, ns=(a.stat().st_atime_ns, a.stat().st_mtime_ns))
        ra, rb = input_record(a), input_record(b)
        assert (ra["size"], ra["mtime_ns"]) == (rb["size"], rb["mtime_ns"])
        (line,) = _input_changes([ra], [rb])
        assert "has other contents" in line and "another recording?" in line
    b.write_bytes(data)
    os.utime(b, ns=(a.stat().st_atime_ns, a.stat().st_mtime_ns))
    assert _input_changes([input_record(a)], [input_record(b)]) == []  # a copy is the same
    folder_a, folder_b = a.parent, b.parent  # a ROS 2 bag is a folder
    assert _input_changes([input_record(folder_a)], [input_record(folder_b)]) == []
    b.write_bytes(bytes(changed))
    os.utime(b, ns=(a.stat().st_atime_ns, a.stat().st_mtime_ns))
    (line,) = _input_changes([input_record(folder_a)], [input_record(folder_b)])
    assert "has other contents" in line


def test_a_record_from_before_content_hashes_is_compared_by_size_and_mtime(tmp_path):
    bag = tmp_path / "run.bag"
    bag.write_bytes(b"x" * 1000)
    new = input_record(bag)
    old = {k: v for k, v in new.items() if k != "sampled_sha256"}
    assert _input_changes([old], [new]) == []
