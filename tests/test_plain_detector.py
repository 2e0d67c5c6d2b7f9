"""tools/plain_detector.py, the benchmarks' plain reference: it finds the pipe on rendered pairs."""

from __future__ import annotations

import importlib
import sys

import numpy as np
import pytest
from conftest import REPO, make_scene

from pipevision.sim.render.renderer import Renderer


def _plain():
    sys.path.insert(0, str(REPO / "tools"))  # a script's module, beside the benchmarks
    try:
        return importlib.import_module("plain_detector")
    finally:
        sys.path.remove(str(REPO / "tools"))


@pytest.mark.parametrize("seed", [3, 4])
def test_plain_detector_finds_the_axis_roughly(sim_rig, robot, seed):
    plain = _plain()
    scene = make_scene(robot, seed)  # the arm stowed: the plain detector masks no arm
    pair = Renderer(sim_rig, "clear", robot=robot).render(scene, seed)
    axis = plain.detect(pair.left, pair.right, sim_rig)
    assert axis is not None
    truth = pair.truth.pipes[0]
    angle = np.degrees(np.arccos(min(1.0, abs(axis.direction @ truth.axis_dir))))
    w = truth.axis_point - axis.point
    assert angle < 5.0 and np.linalg.norm(w - (w @ axis.direction) * axis.direction) < 0.05
