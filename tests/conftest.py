"""Shared factories: the simulated rig, the robot model, small renderers and seeded scenes."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared"
SHARED_DATA = SHARED / "data"


def needs_shared(path: Path) -> pytest.MarkDecorator:
    """Mark a test that reads `path` under ../shared: skipped where it is absent, but in CI
    (CI=true) the test runs and fails on the missing file instead (`require_shared`)."""
    return pytest.mark.skipif(
        not path.exists() and os.environ.get("CI", "").lower() != "true",
        reason=f"{path} not present (outside CI)",
    )


def require_shared(path: Path) -> Path:
    """`path` under ../shared; a missing one fails in CI (CI=true) and skips elsewhere."""
    if not path.exists():
        if os.environ.get("CI", "").lower() == "true":
            pytest.fail(f"{path} is missing: CI must have ../shared beside the checkout")
        pytest.skip(f"{path} not present (outside CI)")
    return path


def require_extra(path: Path, source: str) -> Path:
    """`path` of a data set that neither the project nor ../shared ships (one a developer
    brought beside ../shared/data from `source`): skipped wherever it is absent, CI included."""
    if not path.exists():
        pytest.skip(f"{path} not present: an extra data set, from {source}")
    return path


@pytest.fixture(scope="session")
def sim_rig():
    """The full-resolution (1292x964) simulated stereo rig of calib/sim."""
    from pipevision.calib_files import load_stereo

    return load_stereo(REPO / "calib" / "sim")


@pytest.fixture(scope="session")
def small_rig(sim_rig):
    """calib/sim scaled to 323x241 (factor 0.25): cheap renders with the same optics."""
    return sim_rig.scaled(0.25)


@pytest.fixture(scope="session")
def cli_pair(tmp_path_factory, small_rig):
    """`pipevision render` of a 323x241 pair, seed 2 (the render command's real run)."""
    from pipevision.calib_files import save_stereo
    from pipevision.cli import main

    root = tmp_path_factory.mktemp("cli_pair")
    save_stereo(small_rig, root / "calib")
    out = root / "pair"
    assert main(["render", "--calib", str(root / "calib"), "--seed", "2", "--out", str(out)]) == 0
    return out


@pytest.fixture(scope="session")
def robot():
    from pipevision.robot import RobotModel

    return RobotModel.load()


def make_scene(robot, seed: int = 0, **cfg):
    """Seed `seed` of the built-in scenario, with ScenarioConfig overrides."""
    from pipevision.sim.render.scenario import ScenarioConfig, random_scene

    return random_scene(np.random.default_rng(seed), robot.T_vehicle_cam, cfg=ScenarioConfig(**cfg))


def scene_truth(sim_rig, robot, seed: int = 0, **cfg):
    """(scene, Truth) of a seeded scenario scene, its geometry only: nothing is rendered."""
    from pipevision.sim.render.truth import CameraTruth, make_truth
    from pipevision.transforms import invert_T

    scene = make_scene(robot, seed, **cfg)
    empty = CameraTruth(np.eye(4), np.zeros((1, 1), np.int16), np.zeros((1, 1), np.float32))
    T_world_cam = scene.T_world_vehicle @ robot.T_vehicle_cam
    T_world_right = T_world_cam @ invert_T(sim_rig.T_right_left)
    return scene, make_truth(scene, T_world_cam, T_world_right, [], empty, empty, "clear")


def expected_T_cam_pipe(end_points_cam: np.ndarray, gravity_cam: np.ndarray) -> np.ndarray:
    """(4, 4) pipe frame built from first principles (docs/frames.md), for test expectations.

    Independent of `frame_from_axis_and_gravity` (which the estimator and the renderer's truth
    both use): origin at mid-pipe, x from end 0 to end 1, z = gravity with its x part removed,
    y = z cross x.
    """
    e0, e1 = np.asarray(end_points_cam, float)
    x = (e1 - e0) / np.linalg.norm(e1 - e0)
    g = np.asarray(gravity_cam, float)
    z = g - np.dot(g, x) * x
    z /= np.linalg.norm(z)
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = x, np.cross(z, x), z, (e0 + e1) / 2.0
    return T


def _over_pipe():
    """The best mission condition, but started over the pipe (no survey): a short trial."""
    import dataclasses

    from pipevision.mission.conditions import mission_condition

    best = mission_condition("dvl_filtered_compensation")
    return dataclasses.replace(best, name="test_over_pipe", start="over_pipe", paper="-")


OVER_PIPE = _over_pipe()


def ray_cylinder_mask(o: np.ndarray, d: np.ndarray, pipe, shape) -> np.ndarray:
    """(H, W) bool: rays o + s d (world, s > 0) that hit the closed cylinder (quadric algebra)."""
    a, c, r, h = pipe.direction_world, pipe.center_world, pipe.radius_m, pipe.length_m / 2
    oc = o - c
    d_perp = d - np.outer(d @ a, a)
    oc_perp = oc - np.outer(oc @ a, a)
    A = np.einsum("ij,ij->i", d_perp, d_perp)
    B = 2 * np.einsum("ij,ij->i", d_perp, oc_perp)
    C = np.einsum("ij,ij->i", oc_perp, oc_perp) - r**2
    disc = B**2 - 4 * A * C
    hit = np.zeros(len(d), bool)
    ok = disc >= 0
    for sign in (-1.0, 1.0):
        s = np.where(ok, (-B + sign * np.sqrt(np.maximum(disc, 0))) / (2 * A), -1.0)
        along = oc @ a + s * (d @ a)
        hit |= ok & (s > 0) & (np.abs(along) <= h)
    for cap in (-h, h):
        s = (cap - oc @ a) / (d @ a)
        p = oc + s[:, None] * d
        radial = p - np.outer(p @ a, a)
        hit |= (s > 0) & (np.einsum("ij,ij->i", radial, radial) <= r**2)
    return hit.reshape(shape)
