"""process-bag's views of a run: `--rerun TARGET` recordings and `--save-overlays ROWS` images."""

from __future__ import annotations

from pathlib import Path

import cv2
import pytest

from pipevision.calib_files import load_stereo
from pipevision.cli import main
from pipevision.errors import UsageError
from pipevision.io.results import read_rows
from pipevision.runs.bag_checks import check_rerun_target
from pipevision.runs.overlay import overlay_wanted, parse_overlay_rows
from pipevision.runs.process_bag import ProcessBagConfig, process_bag
from pipevision.sim.render.render_source import make_sample_bag
from pipevision.vision.pipeline import Pipeline

PNG = b"\x89PNG\r\n\x1a\n"
STOP_AT = [0]  # > 0: `stopping_pipeline` stops the run (Ctrl-C) at this call


class _Stopping:
    """The real pipeline, stopped (KeyboardInterrupt) at its STOP_AT-th frame."""

    def __init__(self, calib_dir: Path) -> None:
        self.pipeline = Pipeline.from_calib(calib_dir)
        self.cfg = self.pipeline.cfg
        self.calls = 0

    def process(self, frame):
        self.calls += 1
        if self.calls == STOP_AT[0]:
            raise KeyboardInterrupt
        return self.pipeline.process(frame)


def stopping_pipeline(calib_dir: Path) -> _Stopping:
    return _Stopping(calib_dir)


def _overlays(folder: Path) -> dict[str, Path]:
    return {p.name: p for p in sorted(folder.glob("*.png"))}


def test_overlay_rows_parse_and_choose():
    assert [parse_overlay_rows(t) for t in ("misses", "all", "every:3")] == [0, 1, 3]
    for bad in ("every:0", "every:", "some", "every:x", "3"):
        with pytest.raises(ValueError, match="misses, all or every:N"):
            parse_overlay_rows(bad)
    assert not overlay_wanted(None, 0, False)
    assert overlay_wanted("misses", 5, False) and not overlay_wanted("misses", 5, True)
    assert [overlay_wanted("every:2", s, True) for s in range(4)] == [True, False, True, False]


def test_overlays_are_drawn_for_the_rows_asked_and_not_again_on_resume(tmp_path):
    bag = make_sample_bag(tmp_path / "s.bag", 4, fmt="ros1", seed=5)
    out = tmp_path / "out"
    cfg = ProcessBagConfig(out_dir=out, save_overlays="every:2")
    STOP_AT[0] = 3  # pairs 0 and 1 done, the run stopped at pair 2
    try:
        with pytest.raises(KeyboardInterrupt):
            process_bag(bag, stopping_pipeline, cfg)
    finally:
        STOP_AT[0] = 0
    folder = out / "s.overlays"
    assert list(_overlays(folder)) == ["000000.png"]
    first = folder / "000000.png"
    stamp = first.stat().st_mtime_ns
    # resumed with every pair asked: only the pairs of this run (2, 3) are drawn
    cfg = ProcessBagConfig(out_dir=out, save_overlays="all")
    report = process_bag(bag, stopping_pipeline, cfg)
    assert report.complete and (report.processed, report.skipped) == (2, 2)
    files = _overlays(folder)
    assert list(files) == ["000000.png", "000002.png", "000003.png"]
    assert first.stat().st_mtime_ns == stamp, "a row done before is not drawn again"
    w, h = load_stereo(out / "s_calib").left.size
    for p in files.values():
        assert p.read_bytes()[:8] == PNG
        assert cv2.imread(str(p)).shape == (h, 2 * w, 3)  # left | right
    # --no-resume starts afresh: the old images go with the old rows
    fresh = ProcessBagConfig(out_dir=out, save_overlays="misses", resume=False)
    report = process_bag(bag, stopping_pipeline, fresh)
    misses = [r["seq"] for r in read_rows(report.rows) if not r["detected"]]
    assert list(_overlays(folder)) == [f"{s:06d}.png" for s in misses]


def test_cli_rerun_file_per_bag_and_overlays(tmp_path, capsys):
    from pipevision.io.rerun.view import verify_recording

    bags = [make_sample_bag(tmp_path / f"{n}.bag", 2, fmt="ros1", seed=6) for n in "ab"]
    out = tmp_path / "out"
    argv = ["process-bag", *map(str, bags), "--out", str(out), "--no-progress"]
    code = main([*argv, "--rerun", str(tmp_path / "rec" / "{bag}.rrd"), "--save-overlays", "all"])
    assert code == 0, capsys.readouterr().err
    for name in "ab":
        ok, text = verify_recording(tmp_path / "rec" / f"{name}.rrd")
        assert ok, text
        assert list(_overlays(out / f"{name}.overlays")) == ["000000.png", "000001.png"]


@pytest.mark.parametrize(
    ("target", "n", "words"),
    [
        ("one.rrd", 2, ("one recording file for 2 bags", "{bag}")),
        ("web", 3, ("--rerun web", "one bag", "rerun+http://")),
    ],
)
def test_several_bags_need_a_target_per_bag(target, n, words):
    with pytest.raises(UsageError) as err:
        check_rerun_target([f"b{i}.bag" for i in range(n)], target)
    assert all(w in str(err.value) for w in words)


def test_one_bag_takes_any_target(tmp_path):
    for target in (str(tmp_path / "x.rrd"), str(tmp_path / "{bag}.rrd"), "web", None):
        check_rerun_target(["b.bag"], target)
    check_rerun_target(["a.bag", "b.bag"], "rerun+http://127.0.0.1:9876/proxy")
