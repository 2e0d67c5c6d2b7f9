"""Seeded pipe-free clutter on the floor in view: rocks, cables and ropes, parts of vehicles.

The hard negatives of a pipe detector: rocks (edges, shadows), cables and ropes (long, straight
or gently curved, but 3-12 mm in radius where the pipe has 50 mm, and often a yellow or orange
rope), and boxes of a vehicle's frame or floats (straight parallel edges, often painted yellow).
"""

from __future__ import annotations

import numpy as np

from pipevision.sim.render.scene import Cable, Clutter, Floor, Part, Pipe, Rock
from pipevision.transforms import make_T, rot_z

# Albedos: rocks grey to brown; ropes yellow, orange, white, black; parts aluminium, yellow, black.
_ROCK_RGB = ((0.30, 0.28, 0.25), (0.22, 0.21, 0.20), (0.40, 0.35, 0.27), (0.18, 0.17, 0.14))
_ROPE_RGB = ((0.75, 0.55, 0.08), (0.80, 0.30, 0.04), (0.70, 0.70, 0.66), (0.05, 0.05, 0.05))
_PART_RGB = ((0.55, 0.56, 0.57), (0.80, 0.60, 0.05), (0.06, 0.06, 0.06))


def random_clutter(
    rng: np.random.Generator,
    floor: Floor,
    T_world_cam: np.ndarray,
    fov_xy: tuple[float, float],
    rocks: int = 0,
    cables: int = 0,
    parts: int = 0,
    avoid: tuple[Pipe, ...] = (),
) -> tuple[Clutter, ...]:
    """Rocks, cables and parts on the floor, in the left camera's view.

    Args:
        rng: the source of randomness.
        floor: the floor they lie on.
        T_world_cam: (4, 4) the left camera's pose.
        fov_xy: half-extent of the image in normalised coordinates (x/z, y/z).
        rocks: how many rocks.
        cables: how many cables and ropes.
        parts: how many vehicle parts.
        avoid: pipes to keep rocks and parts 15 cm away from (cables may cross them).
    """
    items: list[Clutter] = []
    for _ in range(rocks):
        c = _spot(rng, floor, T_world_cam, fov_xy, avoid)
        a = float(rng.uniform(0.06, 0.25))
        semi = (a, a * float(rng.uniform(0.6, 1.0)), a * float(rng.uniform(0.4, 0.8)))
        centre = (c[0], c[1], floor.depth_m + semi[2] * rng.uniform(0.1, 0.5))  # partly buried
        yaw, seed = float(rng.uniform(0, np.pi)), int(rng.integers(1 << 30))
        items.append(Rock(centre, semi, yaw, 0.25, seed, _ROCK_RGB[int(rng.integers(4))]))
    for _ in range(cables):
        items.append(_cable(rng, floor, _spot(rng, floor, T_world_cam, fov_xy, ())))
    for _ in range(parts):
        c = _spot(rng, floor, T_world_cam, fov_xy, avoid)
        size = (
            float(rng.uniform(0.2, 0.6)),
            float(rng.uniform(0.08, 0.3)),
            float(rng.uniform(0.04, 0.2)),
        )
        yaw = float(rng.uniform(-np.pi, np.pi))
        T = make_T(rot_z(yaw), (c[0], c[1], floor.depth_m - size[2] / 2))
        items.append(Part(size, T, _PART_RGB[int(rng.integers(len(_PART_RGB)))]))
    return tuple(items)


def _cable(rng: np.random.Generator, floor: Floor, c: np.ndarray) -> Cable:
    """A cable or rope lying on the floor through c: 1-3 m long, a gentle random curve."""
    radius = float(rng.uniform(0.003, 0.012))
    length = rng.uniform(1.0, 3.0)
    yaw = rng.uniform(-np.pi, np.pi)
    curvature = rng.uniform(-0.6, 0.6)  # [1/m]
    s = np.linspace(-length / 2, length / 2, 13)
    heading = yaw + curvature * s
    xy = np.cumsum(np.column_stack([np.cos(heading), np.sin(heading)]) * (length / 12), axis=0)
    xy += c[:2] - xy[6]
    z = floor.depth_m - radius
    points = tuple((float(x), float(y), z) for x, y in xy)
    return Cable(points, radius, _ROPE_RGB[int(rng.integers(len(_ROPE_RGB)))])


def _spot(
    rng: np.random.Generator,
    floor: Floor,
    T_world_cam: np.ndarray,
    fov_xy: tuple[float, float],
    avoid: tuple[Pipe, ...],
) -> np.ndarray:
    """(2,) a floor point (x, y) [m] seen by the camera, 15 cm or more from the pipes' axes."""
    R, o = T_world_cam[:3, :3], T_world_cam[:3, 3]
    for _ in range(100):
        ray = R @ np.array([*(rng.uniform(-1, 1, 2) * np.asarray(fov_xy)), 1.0])
        if ray[2] <= 1e-3:
            continue
        p = o + ray * (floor.depth_m - o[2]) / ray[2]
        if all(_axis_distance(p, pipe) > pipe.radius_m + 0.15 for pipe in avoid):
            return p[:2]
    return p[:2]


def _axis_distance(p: np.ndarray, pipe: Pipe) -> float:
    """Distance [m] of p (3,) from the pipe's axis segment, in the floor's plane (x, y)."""
    a, b = np.asarray(pipe.end0_world)[:2], np.asarray(pipe.end1_world)[:2]
    t = np.clip(np.dot(p[:2] - a, b - a) / max(np.dot(b - a, b - a), 1e-12), 0.0, 1.0)
    return float(np.linalg.norm(p[:2] - (a + t * (b - a))))
