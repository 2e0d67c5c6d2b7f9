"""A rejected stereo hypothesis repaired: its wrong limb found again where the others put it.

Renders as `tools/bench_any_pipe.py` makes them (calib/sim binned 2x2 to 646x482, matte pipes,
`random_scene` seeds of its tables, noise seed = scene seed), default settings unless a test
turns the repair off (`limb_repair_band_px: 0`).
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import make_scene
from test_any_pipe import axis_errors, found
from test_colour_free_edges import _run

import pipevision.vision.pipeline as pipeline_module
from pipevision.errors import ConfigError
from pipevision.sim.render.renderer import Renderer
from pipevision.vision.pipeline import PipelineConfig
from pipevision.vision.pose.true_lines import true_limb_lines

NO_REPAIR = PipelineConfig(limb_repair_band_px=0.0)


@pytest.fixture(scope="module")
def binned(sim_rig, robot):
    return Renderer(sim_rig, "clear", robot=robot, binning=2)


@pytest.mark.parametrize(
    ("colour", "seed", "right", "limb", "why"),
    [
        ("white", 1, True, 0, "a grout line (contrast 75) 10 px beside the upper limb (16)"),
        ("grey", 7, True, 1, "the lower limb 5 px inside, on the shading"),
    ],
)
def test_one_wrong_limb_is_found_again(binned, robot, colour, seed, right, limb, why):
    """Three limbs right, one wrong (`why`): rejected without the repair, found with it."""
    scene = make_scene(robot, seed, floor_kind="tiles", pipe_colour=colour, pipe_material="matte")
    off, truth = _run(binned, robot, scene, seed, NO_REPAIR)
    assert off.axis is None and off.failed_stage == "axis", off.reason
    det, _ = _run(binned, robot, scene, seed)
    pipe = truth.pipes[0]
    assert found(det, pipe), det.reason or axis_errors(det, pipe)
    before = (off.stereo2d.right if right else off.stereo2d.left).lines
    after = (det.stereo2d.right if right else det.stereo2d.left).lines
    assert before is not None and after is not None
    K = (binned.out_rig.right if right else binned.out_rig.left).K
    p, u = pipe.axis_point, pipe.axis_dir
    if right:
        T = binned.out_rig.T_right_left
        p, u = T[:3, :3] @ p + T[:3, 3], T[:3, :3] @ u
    true = true_limb_lines(K, p, u, pipe.radius)[limb]

    def offset(lines) -> float:
        ends = (lines.upper, lines.lower)[limb].endpoints
        return float(np.mean([abs(true @ np.append(e, 1.0)) for e in ends]))

    assert offset(before) > 3.0 and offset(after) < 0.7, (offset(before), offset(after))
    # the other image's limbs are those measured
    other = (off.stereo2d.left, det.stereo2d.left) if right else (off.stereo2d.right,
                                                                  det.stereo2d.right)  # fmt: skip
    for a, b in zip(*((d.lines.upper, d.lines.lower) for d in other), strict=True):
        assert np.array_equal(a.line, b.line)


@pytest.mark.parametrize(("colour", "seed"), [("grey", 5), ("white", 5)])
def test_the_same_wrong_limb_in_both_images_is_found_again(binned, robot, colour, seed):
    """The lit top of a pale pipe on pale tiles, nearly invisible in both images (contrast 3-4):
    both upper limbs on some other edge; the lower two give the axis, both uppers are found
    again near where it puts them."""
    scene = make_scene(robot, seed, floor_kind="tiles", pipe_colour=colour, pipe_material="matte")
    off, truth = _run(binned, robot, scene, seed, NO_REPAIR)
    assert off.axis is None and off.failed_stage == "axis", off.reason
    det, _ = _run(binned, robot, scene, seed)
    assert found(det, truth.pipes[0]), det.reason or axis_errors(det, truth.pipes[0])
    angle, dist = axis_errors(det, truth.pipes[0])
    assert angle < 0.2 and dist < 0.005


def test_both_limbs_of_one_image_are_found_again(sim_rig, robot):
    """A black pipe in slightly turbid water: the left image's two limbs on faint edges (contrast
    4-6), the right's right; the right pair's axis puts the left limbs where they are found."""
    turbid = Renderer(sim_rig, "slightly_turbid", robot=robot, binning=2)
    scene = make_scene(robot, 0, floor_kind="tiles", pipe_colour="black", pipe_material="matte")
    off, truth = _run(turbid, robot, scene, 0, NO_REPAIR)
    assert off.axis is None and off.failed_stage == "axis", off.reason
    det, _ = _run(turbid, robot, scene, 0)
    assert found(det, truth.pipes[0]), det.reason or axis_errors(det, truth.pipes[0])
    for a, b in zip((off.stereo2d.right.lines.upper, off.stereo2d.right.lines.lower),
                    (det.stereo2d.right.lines.upper, det.stereo2d.right.lines.lower),
                    strict=True):  # fmt: skip
        assert np.array_equal(a.line, b.line)


def test_an_axis_accepted_loosely_is_repaired_too(binned, robot):
    """A white pipe whose four planes miss their axis by 5 mm RMS, under the test's 1 cm: the
    axis is 1.1 deg off. Repaired (its planes then within 2 mm), it is within 1 deg."""
    scene = make_scene(robot, 9, floor_kind="tiles", pipe_colour="white", pipe_material="matte")
    off, truth = _run(binned, robot, scene, 9, NO_REPAIR)
    rms = float(np.sqrt(np.mean(off.axis.residuals**2)))
    assert off.axis is not None and 0.005 < rms < 0.01 and not found(off, truth.pipes[0])
    det, _ = _run(binned, robot, scene, 9)
    assert found(det, truth.pipes[0]), det.reason or axis_errors(det, truth.pipes[0])
    assert float(np.sqrt(np.mean(det.axis.residuals**2))) < 0.002


@pytest.mark.parametrize(("seed", "cables", "parts"), [(5003, 3, 0), (5054, 0, 2)])
def test_a_pipe_free_pair_the_repair_tries_gives_no_detection(
    binned, robot, monkeypatch, seed, cables, parts
):
    """Ropes (5003) or vehicle parts (5054) on tiles, four limbs that miss one cylinder: the
    repair is tried and finds no pipe (the bench's pipe-free pairs of those seeds)."""
    calls: list = []
    real = pipeline_module.repair_limbs

    def spy(*args, **kwargs):
        out = real(*args, **kwargs)
        calls.append(out)
        return out

    monkeypatch.setattr(pipeline_module, "repair_limbs", spy)
    scene = make_scene(robot, seed, floor_kind="tiles", with_pipe=False, cables=cables,
                       parts=parts)  # fmt: skip
    det, _ = _run(binned, robot, scene, seed)
    assert calls == [None]
    assert det.axis is None and det.failed_stage == "axis"
    assert "miss the fitted axis" in det.reason


@pytest.mark.parametrize(("field", "value"), [("limb_repair_band_px", -1.0),
                                              ("limb_repair_rms_m", 0.0)])  # fmt: skip
def test_bad_repair_settings_are_config_errors(field, value):
    with pytest.raises(ConfigError, match=field):
        PipelineConfig(**{field: value})
