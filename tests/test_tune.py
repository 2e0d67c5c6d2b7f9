"""`pipevision tune`: settings learned from five frames of a green and of a black pipe."""

from __future__ import annotations

import dataclasses

import cv2
import pytest
from conftest import make_scene
from test_any_pipe import COLOURS, coloured, found

from pipevision.calib_files.ros import save_stereo
from pipevision.cli import main
from pipevision.sim.render.renderer import Renderer
from pipevision.vision.config_file import load_pipeline_config
from pipevision.vision.frame import StereoFrame
from pipevision.vision.pipeline import Pipeline
from pipevision.vision.tuning import NoPipeFound, tune_settings

TUNE_SEEDS = range(300, 305)
HELD_OUT = range(310, 318)


@pytest.fixture(scope="module")
def half_rig(sim_rig):
    return sim_rig.scaled(0.5)


def _frames(rig, robot, rgb, seeds, floor="tiles"):
    renderer = Renderer(rig, "clear", robot=robot)
    out = []
    for seed in seeds:
        scene = coloured(make_scene(robot, seed, arm=None, floor_kind=floor), rgb)
        pair = renderer.render(scene, seed)
        out.append((StereoFrame(pair.left, pair.right, seed), pair.truth.pipes[0]))
    return out


def _rate(rig, cfg, frames) -> float:
    pipeline = Pipeline(rig, cfg, robot=False)
    return sum(found(pipeline.process(f), t) for f, t in frames) / len(frames)


def test_tune_learns_a_green_band_that_takes_the_colour_path(half_rig, robot):
    train = _frames(half_rig, robot, COLOURS["green"], TUNE_SEEDS)
    res = tune_settings(half_rig, [f for f, _ in train], robot=False)
    roi = res.cfg.detect2d.roi
    assert roi.mode == "auto" and roi.hue_scale == "full"
    assert 60 <= roi.hue_min < roi.hue_max <= 120  # green: ~85-140 deg
    assert res.band_recall > 0.8 and res.band_false < 0.02
    assert res.rate_after >= res.rate_before and res.rate_after >= 0.8
    held = _frames(half_rig, robot, COLOURS["green"], HELD_OUT)
    before, after = _rate(half_rig, None, held), _rate(half_rig, res.cfg, held)
    assert after >= before and after >= 0.75, (before, after)
    # the held-out detections came through the learned band (the fast path)
    d = Pipeline(half_rig, res.cfg, robot=False).process(held[0][0])
    assert d.stereo2d.left.diagnostics.roi_mode == "colour"


def test_tune_sends_a_black_pipe_to_the_colour_free_roi(half_rig, robot):
    train = _frames(half_rig, robot, COLOURS["black"], TUNE_SEEDS)
    res = tune_settings(half_rig, [f for f, _ in train], robot=False)
    assert res.cfg.detect2d.roi.mode == "shape"
    assert res.rate_after >= res.rate_before
    held = _frames(half_rig, robot, COLOURS["black"], HELD_OUT)
    before, after = _rate(half_rig, None, held), _rate(half_rig, res.cfg, held)
    assert after >= before and after >= 0.6, (before, after)


def test_tune_refuses_frames_without_a_pipe(half_rig, robot):
    renderer = Renderer(half_rig, "clear", robot=robot)
    frames = []
    for seed in (40, 41):
        scene = dataclasses.replace(make_scene(robot, seed, arm=None), pipes=())
        pair = renderer.render(scene, seed)
        frames.append(StereoFrame(pair.left, pair.right, seed))
    with pytest.raises(NoPipeFound, match="no pipe found in the 2 frames"):
        tune_settings(half_rig, frames, robot=False)


def test_the_cli_writes_a_file_detect_loads_and_refuses_with_exit_1(
    tmp_path, half_rig, robot, capsys
):
    calib = tmp_path / "calib"
    calib.mkdir()
    save_stereo(half_rig, calib)
    frames = _frames(half_rig, robot, COLOURS["green"], TUNE_SEEDS[:3])
    pairs = tmp_path / "pairs"
    pairs.mkdir()
    for i, (f, _) in enumerate(frames):
        cv2.imwrite(str(pairs / f"left_{i}.png"), f.left)
        cv2.imwrite(str(pairs / f"right_{i}.png"), f.right)
    out = tmp_path / "green.yaml"
    assert main(["tune", "--calib", str(calib), str(pairs), "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "before" in text and "after" in text and str(out) in text
    assert load_pipeline_config(out).detect2d.roi.mode == "auto"
    empty = tmp_path / "empty"
    empty.mkdir()
    renderer = Renderer(half_rig, "clear", robot=robot)
    scene = dataclasses.replace(make_scene(robot, 40, arm=None), pipes=())
    pair = renderer.render(scene, 40)
    cv2.imwrite(str(empty / "left_0.png"), pair.left)
    cv2.imwrite(str(empty / "right_0.png"), pair.right)
    code = main(["tune", "--calib", str(calib), str(empty), "--out", str(tmp_path / "x.yaml")])
    err = capsys.readouterr().err
    assert code == 1 and "no pipe found" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "x.yaml").exists()


def test_tune_reads_a_bag(tmp_path, half_rig, robot):
    from pipevision.io.bags.writer import write_stereo_bag
    from pipevision.runs.tune_files import tune_files

    calib = tmp_path / "calib"
    calib.mkdir()
    save_stereo(half_rig, calib)
    frames = [
        dataclasses.replace(f, stamp_ns=(i + 1) * 100_000_000, seq=i)
        for i, (f, _) in enumerate(_frames(half_rig, robot, COLOURS["green"], TUNE_SEEDS[:3]))
    ]
    bag = write_stereo_bag(tmp_path / "green.bag", frames, half_rig, fmt="ros1")
    job = tune_files(calib, bag, tmp_path / "green.yaml")
    assert job.n_frames == 3 and job.result.n_learned >= 2
    assert load_pipeline_config(job.out).detect2d.roi.mode == "auto"
