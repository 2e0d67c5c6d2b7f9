"""Pipes of any colour (issue 25): found with the default settings, no pipe where there is none.

Low-resolution renders (calib/sim at half size, 646x482) of seeded scenes: eight pipe colours
on tiles and on sand in clear water, pipe-free floors (also in turbid water), and an approach
tracked after a colour-free detection.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from conftest import make_scene

from pipevision.sim.render.materials import PIPE_COLOURS
from pipevision.sim.render.renderer import Renderer
from pipevision.vision.frame import StereoFrame
from pipevision.vision.line_tracking import LineTrackingConfig
from pipevision.vision.pipeline import Pipeline, PipelineConfig

#: the pipes a user meets: the renderer's named albedos (`Pipe.rgb`)
COLOURS = PIPE_COLOURS


@pytest.fixture(scope="module")
def half_rig(sim_rig):
    return sim_rig.scaled(0.5)


@pytest.fixture(scope="module")
def clear(half_rig, robot):
    return Renderer(half_rig, "clear", robot=robot)


def coloured(scene, rgb):
    return dataclasses.replace(scene, pipes=(dataclasses.replace(scene.pipes[0], rgb=rgb),))


def axis_errors(det, truth) -> tuple[float, float]:
    """(angle [deg], distance of the true axis point from the fitted axis [m])."""
    u, p = det.axis.direction, det.axis.point
    angle = float(np.degrees(np.arccos(min(1.0, abs(u @ truth.axis_dir)))))
    w = truth.axis_point - p
    return angle, float(np.linalg.norm(w - (w @ u) * u))


def found(det, truth) -> bool:
    if det.axis is None:
        return False
    angle, dist = axis_errors(det, truth)
    return angle < 1.0 and dist < 0.02


# -- eight colours, default settings --------------------------------------------------------

#: seeded scenes (`make_scene`, arm stowed) each colour is tested on, per floor
SEEDS = (500, 501, 503)


@pytest.fixture(scope="module")
def colour_detections(half_rig, robot, clear):
    """(floor, colour) -> [(detection, truth)] over SEEDS, default settings."""
    pipeline = Pipeline(half_rig, robot=robot)
    out: dict[tuple[str, str], list] = {}
    for floor in ("tiles", "sand"):
        for seed in SEEDS:
            scene = make_scene(robot, seed, arm="stowed", floor_kind=floor)
            for name, rgb in COLOURS.items():
                pair = clear.render(coloured(scene, rgb), seed)
                frame = StereoFrame(pair.left, pair.right, seed, q_arm=scene.q_arm)
                det = pipeline.process(frame)
                out.setdefault((floor, name), []).append((det, pair.truth.pipes[0]))
    return out


@pytest.mark.parametrize(("floor", "colour"), [(f, c) for c in COLOURS for f in ("tiles", "sand")])
def test_every_colour_is_found_within_1_deg_and_2_cm(colour_detections, floor, colour):
    """Default settings (roi.mode auto): found in at least 2 of the 3 seeded scenes."""
    runs = colour_detections[(floor, colour)]
    hits = [found(det, truth) for det, truth in runs]
    why = [
        det.reason or axis_errors(det, t) for (det, t), ok in zip(runs, hits, strict=True) if not ok
    ]
    assert sum(hits) >= 2, f"{colour} on {floor}: {sum(hits)}/{len(hits)}; {why}"


def test_yellow_and_orange_still_take_the_colour_path(colour_detections):
    for floor in ("tiles", "sand"):
        for colour in ("yellow", "orange"):
            for det, truth in colour_detections[(floor, colour)]:
                assert found(det, truth)
                assert det.stereo2d.left.diagnostics.roi_mode == "colour"
                assert "left_shape" not in det.times_ms


def test_chromatic_pipes_other_than_yellow_need_the_colour_free_roi(colour_detections):
    for colour in ("green", "red", "blue", "black"):
        dets = [d for d, t in colour_detections[("tiles", colour)] if found(d, t)]
        assert dets and all(d.stereo2d.left.diagnostics.roi_mode == "shape" for d in dets)


# -- no pipe, no detection ------------------------------------------------------------------


@pytest.mark.parametrize(
    ("floor", "water"),
    [("tiles", "clear"), ("sand", "clear"), ("tiles", "slightly_turbid"), ("sand", "night")],
)
def test_pipe_free_scenes_give_no_detection(half_rig, robot, floor, water):
    """Floors without a pipe (a Scene with no pipes): no axis in any of them."""
    renderer = Renderer(half_rig, water, robot=robot)
    pipeline = Pipeline(half_rig, robot=robot)
    for seed in range(40, 44):
        scene = dataclasses.replace(make_scene(robot, seed, floor_kind=floor), pipes=())
        pair = renderer.render(scene, seed)
        det = pipeline.process(StereoFrame(pair.left, pair.right, seed, q_arm=scene.q_arm))
        assert det.axis is None, f"{floor}/{water} seed {seed}: a pipe where there is none"
        assert "shape" in det.reason  # the colour-free ROI was tried too, and said why not


# -- tracking after a colour-free detection -------------------------------------------------


def test_a_grey_pipe_found_without_colour_is_then_tracked(half_rig, robot):
    from pipevision.sim.render.approach import ApproachConfig, approach_scenes

    renderer = Renderer(half_rig, "clear", robot=robot)
    # seed 3: found on the first frame (seeds 0-2 are not: docs/detection.md, what fails)
    scenes = approach_scenes(robot.T_vehicle_cam, 3, ApproachConfig(n_frames=6, arm_from=2.0))
    cfg = PipelineConfig(line_tracking=LineTrackingConfig(enabled=True))
    pipeline = Pipeline(half_rig, cfg, robot=robot)
    dets, truths = [], []
    for i, scene in enumerate(scenes):
        pair = renderer.render(coloured(scene, COLOURS["grey"]), i)
        frame = StereoFrame(pair.left, pair.right, int(i * 1e9 / 15), q_arm=scene.q_arm, seq=i)
        dets.append(pipeline.process(frame))
        truths.append(pair.truth.pipes[0])
    first = dets[0]
    assert first.mode == "detect" and found(first, truths[0])
    assert first.stereo2d.left.diagnostics.roi_mode == "shape"
    tracked = [d for d in dets[1:] if d.mode == "track"]
    assert len(tracked) >= 4, [d.mode_note for d in dets]
    assert all(d.stereo2d.left.diagnostics.roi_mode == "shape" for d in tracked)
    assert all(found(d, t) for d, t in zip(dets, truths, strict=True))
