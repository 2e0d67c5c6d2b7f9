"""The published covariances against the renderer's truth: NEES on seeded renders, and the
observable covariance without gravity in the JSON and the stream message (issue 26)."""

from __future__ import annotations

import sys

import numpy as np
import pytest
from conftest import REPO

from pipevision.io.stream import contract
from pipevision.io.stream.poses import pose_message
from pipevision.sim.render.scenario import ScenarioConfig, random_scene
from pipevision.vision.frame import StereoFrame

sys.path.insert(0, str(REPO / "tools"))
import bench_consistency as bench  # noqa: E402


@pytest.fixture(scope="module")
def clear():
    return bench._setup("clear", 2)


def _pair(st, seed):
    rng = np.random.default_rng(seed)
    scene = random_scene(rng, st["robot"].T_vehicle_cam, cfg=ScenarioConfig(range_m=(1.0, 2.5)))
    return scene, st["renderer"].render(scene, seed)


def test_without_gravity_the_json_has_the_observable_covariance(clear):
    scene, pair = _pair(clear, 11)
    det = clear["pipeline"].process(StereoFrame(pair.left, pair.right, 0, q_arm=scene.q_arm))
    doc = det.to_json()
    assert doc["detected"] and doc["end_point"] is not None
    assert doc["T_cam_pipe"] is None and doc["covariance"] is None  # the roll is unobservable
    C6 = np.array(doc["cov_axis"])
    C5 = np.array(doc["cov_observable"])
    B = np.array(doc["observable_basis"])
    d = np.array(doc["axis_dir"])
    assert C6.shape == (6, 6) and C5.shape == (5, 5) and B.shape == (2, 3)
    assert np.all(np.linalg.eigvalsh(C5) > 0)  # 5 observable DOF, all with a variance
    assert np.linalg.matrix_rank(C6, tol=1e-9 * np.abs(C6).max()) == 5
    np.testing.assert_allclose(B @ d, 0, atol=1e-12)
    np.testing.assert_allclose(C5[4, 4], det.end.sigma_along**2, rtol=1e-6)
    # the direction's covariance has no component along itself (unit length)
    assert abs(d @ C6[3:, 3:] @ d) < 1e-9 * np.trace(C6[3:, 3:])
    msg = pose_message(doc, 1, 0)
    assert not msg["valid"] and np.array(msg["cov_observable"]).shape == (5, 5)
    contract.check_pose(msg)  # the contract accepts it
    bad = dict(msg, cov_observable=np.eye(3).tolist())
    with pytest.raises(contract.MessageError, match="cov_observable"):
        contract.check_pose(bad)


@pytest.mark.slow
@pytest.mark.parametrize("condition", ["clear", "slightly_turbid", "flat_ports"])
def test_nees_on_seeded_renders_is_near_its_degrees_of_freedom(condition):
    """A quick benchmark: 6 scenes x 2 noise draws; the mean NEES of the 2-DOF blocks in a
    band that fails when the sigmas are 3x off (NEES 9x off). Flat ports: the ray fit's own
    covariance plus the pinhole fit's (direction NEES 0.3) failed it."""
    res = []
    for i in range(6):
        res += bench._scene_job((condition, i, 2, 2, False))
    det = [r for r in res if r.get("detected")]
    assert len(det) >= 10
    for block in ("position", "direction"):
        nees = np.mean([r[block]["nees"] for r in det])
        assert 0.7 <= nees <= 5.0, (block, nees)
