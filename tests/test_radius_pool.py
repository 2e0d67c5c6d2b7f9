"""The known radius pooled with the limbs' measured width (issue 26): under lamps, the pipe's
shadow on the floor beside each limb widens it, and the axis at the known radius moves towards
the camera by (range / radius) x that bias; the pool follows the free-radius fit there."""

from __future__ import annotations

import sys
from dataclasses import replace

import numpy as np
import pytest
from conftest import REPO

from pipevision.sim.render.scenario import ScenarioConfig, random_scene
from pipevision.vision.frame import StereoFrame
from pipevision.vision.pipeline import Pipeline
from pipevision.vision.pose.cylinder import fit_axis, isotropic_shapes
from pipevision.vision.pose.radius_nuisance import moved_to, pooled, pooled_radius, refit_from
from pipevision.vision.pose.true_lines import limb_planes

sys.path.insert(0, str(REPO / "tools"))
import bench_consistency as bench  # noqa: E402


def _stereo_axis(radius=0.05, true_radius=0.05):
    """The known-radius fit to four exact tangent planes of a cylinder 2 m ahead, two cameras."""
    p, d = np.array([0.1, 0.05, 2.0]), np.array([1.0, 0.2, 0.1]) / np.linalg.norm([1, 0.2, 0.1])
    planes, centres = [], []
    for c in (np.zeros(3), np.array([0.12, 0.0, 0.0])):
        for n in limb_planes(p - c, d, true_radius):
            planes.append(np.r_[n, -n @ c])
            centres.append(c)
    P, C = np.array(planes), np.array(centres)
    return fit_axis(P, radius, centres=C, sigma_rad=1e-4), P, C


def test_the_pool_weighs_the_known_and_the_fitted_radius_by_their_variances():
    axis = replace(_stereo_axis()[0], radius=0.05, radius_fit=0.053, radius_sigma=0.001)
    r, s = pooled_radius(axis, 0.001)  # equal sigmas: halfway, sigma / sqrt(2)
    assert r == pytest.approx(0.0515) and s == pytest.approx(0.001 / np.sqrt(2))
    r, s = pooled_radius(axis, 0.003)  # a measured bias of 3 mm: 9:1 for the fit
    assert r == pytest.approx(0.05 + 0.9 * 0.003) and s == pytest.approx(0.003 / np.sqrt(10))
    r, s = pooled_radius(axis, 0.00005)  # the floor: the known radius stays
    assert abs(r - 0.05) < 1e-5
    for none in (replace(axis, radius_fit=None), replace(axis, radius_sigma=None)):
        assert pooled_radius(none, 0.001) == (0.05, 0.001)  # no free fit: nothing to pool


def test_moved_to_refits_at_the_radius_the_planes_were_made_with():
    """Planes of a 52 mm cylinder fitted at 50 mm, then moved to 52 mm: the true axis again."""
    axis, P, C = _stereo_axis(radius=0.05, true_radius=0.052)
    p_true = np.array([0.1, 0.05, 2.0])
    off = np.linalg.norm(np.cross(axis.point - p_true, axis.direction))
    assert off > 0.02  # the known radius puts it centimetres closer
    moved = moved_to(axis, refit_from(axis, P, C, 1e-8 * isotropic_shapes(P[:, :3])), 0.052)
    assert moved.radius == 0.052 and moved.direction @ axis.direction > 0
    assert np.linalg.norm(np.cross(moved.point - p_true, moved.direction)) < 1e-6
    assert moved_to(axis, lambda r: None, 0.052) is axis  # a failed refit: unchanged


def test_pooled_moves_the_axis_only_when_there_is_a_free_fit_to_pool():
    axis, P, C = _stereo_axis(radius=0.05, true_radius=0.052)
    covs = 1e-8 * isotropic_shapes(P[:, :3])
    none = replace(axis, radius_fit=None)
    assert pooled(none, 0.001, P, C, covs) == (none, 0.001)  # the same object: no refit
    fitted = replace(axis, radius_fit=0.052, radius_sigma=0.001)
    moved, s = pooled(fitted, 0.001, P, C, covs)
    r, s_expected = pooled_radius(fitted, 0.001)
    assert moved.radius == r == pytest.approx(0.051) and s == s_expected
    p_true = np.array([0.1, 0.05, 2.0])
    off = [np.linalg.norm(np.cross(a.point - p_true, a.direction)) for a in (axis, moved)]
    assert off[1] < 0.6 * off[0]  # halfway to the planes' radius: much nearer the truth


@pytest.mark.slow
def test_under_lamps_the_pool_brings_the_axis_back_to_its_range():
    """Night scenes whose lamp shadows bias the limbs 0.3-0.7 px outwards (bench seeds 0, 2, 4):
    the pooled axis is no farther from the truth than the known-radius one on any scene, and
    nearer by a third over the three (38 mm -> 23 mm when written; r_fit 1.9-2.2 mm over)."""
    st = bench._setup("night", 2)
    plain = Pipeline(st["rig"], replace(st["pipeline"].cfg, pool_radius=False), robot=st["robot"])
    total = np.zeros(2)
    for index in (0, 2, 4):
        seed = 7919 * (bench.CONDITIONS.index("night") + 1) + index
        scene = random_scene(
            np.random.default_rng(seed), st["robot"].T_vehicle_cam,
            cfg=ScenarioConfig(range_m=(1.0, 2.5)),
        )  # fmt: skip
        pair = st["renderer"].render(scene, 1000 * seed)
        t = pair.truth.pipes[0]
        errs: list[float] = []
        for pipe in (plain, st["pipeline"]):
            det = pipe.process(StereoFrame(pair.left, pair.right, 0, q_arm=scene.q_arm))
            assert det.detected
            w = det.axis_point - t.axis_point
            errs.append(float(np.linalg.norm(w - (w @ t.axis_dir) * t.axis_dir)))
        assert errs[1] <= errs[0], (index, errs)
        total += np.array(errs)
    assert total[1] < 0.7 * total[0], total
