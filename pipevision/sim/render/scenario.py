"""Seeded scenes for tests and benchmarks: a pipe on the pool floor in view of the left camera."""

from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass

import numpy as np

from pipevision.errors import ConfigError, check_count, check_positive
from pipevision.pipe_spec import PIPE_LENGTH_M, PIPE_RADIUS_M
from pipevision.robot import Q_ARM_GRASP
from pipevision.sim.render.clutter import random_clutter
from pipevision.sim.render.materials import pipe_colour, pipe_material
from pipevision.sim.render.scene import Clutter, Floor, Pipe, Scene, vehicle_pose
from pipevision.sim.render.truth import LABEL_CLUTTER

# Arm postures [rad] (arm_joint_1..7). "stowed" keeps the arm folded out of the cameras' view;
# "reach" is the robot model's grasp posture: the gripper in front of the cameras, over the floor.
ARM_POSTURES: dict[str, tuple[float, ...]] = {
    "stowed": (0.0, 1.2, -2.2, 0.0, 1.0, 0.0, 0.0),
    "reach": tuple(float(q) for q in Q_ARM_GRASP),
}


MAX_CLUTTER = 256 - LABEL_CLUTTER  # clutter items of one scene: labels 100-255 of the albedo table


@dataclass(frozen=True)
class ScenarioConfig:
    """Ranges the seeded scenes are drawn from."""

    floor_depth_m: float = 4.0  # pool floor depth (NED z) [m]
    floor_kind: str = "tiles"  # "tiles", "sand" or "ripples" (scene.FLOOR_KINDS)
    range_m: tuple[float, float] = (1.0, 2.5)  # camera-to-pipe-centre distance [m]
    pipe_length_m: float = PIPE_LENGTH_M  # [m]
    pipe_radius_m: float = PIPE_RADIUS_M  # [m]
    clearance_m: float = 0.03  # gap between the pipe and the floor (supports) [m]
    max_offset: float = 0.2  # pipe centre within this normalised distance of the optical axis
    ends_in_view: bool = True  # resample until both ends are inside the image
    arm: str | None = "stowed"  # a key of ARM_POSTURES, or None for no arm
    under_gripper: bool = False  # put the pipe just below the gripper (the arm then occludes it)
    pipe_colour: str = "yellow"  # a key of materials.PIPE_COLOURS
    pipe_material: str = "matte"  # a key of materials.PIPE_MATERIALS
    with_pipe: bool = True  # False: the same scene without its pipe (pipe-free benchmarks)
    rocks: int = 0  # rocks on the floor in view
    cables: int = 0  # cables and ropes on the floor in view
    parts: int = 0  # vehicle parts (boxes) on the floor in view

    def __post_init__(self) -> None:
        """Check the lengths and counts (a wrong one would fail deep inside the draw)."""
        for name in ("floor_depth_m", "pipe_length_m", "pipe_radius_m"):
            check_positive(f"ScenarioConfig.{name}", getattr(self, name))
        if self.clearance_m != 0:
            check_positive("ScenarioConfig.clearance_m", self.clearance_m, " (or 0)")
        lo, hi = self.range_m
        check_positive("ScenarioConfig.range_m[0]", lo)
        check_positive("ScenarioConfig.range_m[1]", hi)
        if lo > hi:
            raise ConfigError(f"ScenarioConfig.range_m must be (near, far), got {self.range_m}")
        for name in ("rocks", "cables", "parts"):
            check_count(f"ScenarioConfig.{name}", getattr(self, name))
        n_clutter = self.rocks + self.cables + self.parts
        if n_clutter > MAX_CLUTTER:  # each item has its own label, 100-255 of the uint8 map
            raise ConfigError(
                f"at most {MAX_CLUTTER} clutter items fit one scene (rocks + cables + parts), "
                f"got {n_clutter}"
            )
        if self.arm is not None and self.arm not in ARM_POSTURES:
            raise ConfigError(
                f"ScenarioConfig.arm {self.arm!r} unknown; expected one of "
                f"{sorted(ARM_POSTURES)} or None"
            )


def random_scene(
    rng: np.random.Generator,
    T_vehicle_cam: np.ndarray,
    fov_xy: tuple[float, float] = (0.5, 0.38),
    cfg: ScenarioConfig | None = None,
) -> Scene:
    """A level vehicle above a pipe lying on the floor, the pipe in view of the left camera.

    Args:
        rng: the source of randomness (scene = function of its state).
        T_vehicle_cam: (4, 4) left camera pose in the vehicle frame.
        fov_xy: half-extent of the image in normalised coordinates (x/z, y/z), to keep ends in view.
        cfg: the ranges to draw from.
    """
    cfg = cfg or ScenarioConfig()
    if cfg.under_gripper:
        return _dress(_scene_under_gripper(rng, cfg), rng, T_vehicle_cam, fov_xy, cfg)
    floor = Floor(
        depth_m=cfg.floor_depth_m, kind=cfg.floor_kind, tile_yaw_rad=float(rng.uniform(0, np.pi))
    )
    z_axis = cfg.floor_depth_m - cfg.pipe_radius_m - cfg.clearance_m
    for _ in range(200):
        yaw = float(rng.uniform(-np.pi, np.pi))
        T_world_vehicle = vehicle_pose(0.0, 0.0, 0.0, yaw)
        T_world_cam = T_world_vehicle @ T_vehicle_cam
        ray = np.array([*rng.uniform(-cfg.max_offset, cfg.max_offset, 2), 1.0])
        d = T_world_cam[:3, :3] @ ray
        r = float(rng.uniform(*cfg.range_m))
        c = T_world_cam[:3, 3] + d / np.linalg.norm(d) * r
        # Put the vehicle at the depth that brings this point onto the pipe's axis height.
        depth = z_axis - c[2]
        T_world_vehicle = vehicle_pose(0.0, 0.0, depth, yaw)
        c[2] = z_axis
        pipe_yaw = float(rng.uniform(-np.pi, np.pi))
        pipe = Pipe.lying_on_floor(
            (float(c[0]), float(c[1])),
            pipe_yaw,
            floor,
            length_m=cfg.pipe_length_m,
            radius_m=cfg.pipe_radius_m,
            clearance_m=cfg.clearance_m,
        )
        if cfg.ends_in_view and not _ends_in_view(pipe, T_world_vehicle @ T_vehicle_cam, fov_xy):
            continue
        q_arm = None if cfg.arm is None else np.array(ARM_POSTURES[cfg.arm])
        scene = Scene(floor=floor, pipes=(pipe,), T_world_vehicle=T_world_vehicle, q_arm=q_arm)
        return _dress(scene, rng, T_vehicle_cam, fov_xy, cfg)
    raise ConfigError("could not place a pipe in view in 200 draws: widen ScenarioConfig ranges")


def _scene_under_gripper(rng: np.random.Generator, cfg: ScenarioConfig) -> Scene:
    """The pipe a few cm below the gripper of the arm in its `cfg.arm` posture, as at a grasp."""
    posture = cfg.arm or "reach"
    q_arm = np.array(ARM_POSTURES[posture])
    ee_vehicle = _ee_in_vehicle(posture)
    yaw = float(rng.uniform(-np.pi, np.pi))
    floor = Floor(
        depth_m=cfg.floor_depth_m, kind=cfg.floor_kind, tile_yaw_rad=float(rng.uniform(0, np.pi))
    )
    below = float(rng.uniform(0.0, 0.08))  # gap between the grasp point and the axis [m]
    z_axis = cfg.floor_depth_m - cfg.pipe_radius_m - cfg.clearance_m
    T_world_vehicle = vehicle_pose(0.0, 0.0, z_axis - ee_vehicle[2] - below, yaw)
    c = T_world_vehicle[:3, :3] @ ee_vehicle + T_world_vehicle[:3, 3]
    pipe_yaw = yaw + np.pi / 2 + float(rng.uniform(-0.5, 0.5))  # roughly across the vehicle
    shift = float(rng.uniform(-0.15, 0.15)) * np.array([np.cos(pipe_yaw), np.sin(pipe_yaw)])
    pipe = Pipe.lying_on_floor(
        (float(c[0] + shift[0]), float(c[1] + shift[1])),
        pipe_yaw,
        floor,
        length_m=cfg.pipe_length_m,
        radius_m=cfg.pipe_radius_m,
        clearance_m=cfg.clearance_m,
    )
    return Scene(floor=floor, pipes=(pipe,), T_world_vehicle=T_world_vehicle, q_arm=q_arm)


def _dress(
    scene: Scene,
    rng: np.random.Generator,
    T_vehicle_cam: np.ndarray,
    fov_xy: tuple[float, float],
    cfg: ScenarioConfig,
) -> Scene:
    """The pipe's colour and finish, the clutter, or no pipe, as `cfg` asks.

    Clutter is drawn after the pipe, so a scene without clutter is the same as before it existed.
    """
    rgb, material = pipe_colour(cfg.pipe_colour), pipe_material(cfg.pipe_material)
    pipes = tuple(dataclasses.replace(p, rgb=rgb, material=material) for p in scene.pipes)
    clutter: tuple[Clutter, ...] = ()
    if cfg.rocks or cfg.cables or cfg.parts:
        T_world_cam = scene.T_world_vehicle @ T_vehicle_cam
        avoid = pipes if cfg.with_pipe else ()
        clutter = random_clutter(
            rng, scene.floor, T_world_cam, fov_xy, cfg.rocks, cfg.cables, cfg.parts, avoid
        )
    return dataclasses.replace(scene, pipes=pipes if cfg.with_pipe else (), clutter=clutter)


@functools.lru_cache(maxsize=8)
def _ee_in_vehicle(posture: str) -> np.ndarray:
    """(3,) grasp centre in `vehicle` [m] for a named arm posture (the URDF is read once)."""
    from pipevision.robot import RobotModel

    return RobotModel.load().link_pose(np.array(ARM_POSTURES[posture]), "ee")[:3, 3]


def _ends_in_view(pipe: Pipe, T_world_cam: np.ndarray, fov_xy: tuple[float, float]) -> bool:
    R, t = T_world_cam[:3, :3], T_world_cam[:3, 3]
    margin = pipe.radius_m
    for e in (pipe.end0_world, pipe.end1_world):
        p = R.T @ (np.asarray(e) - t)
        if p[2] <= 0.2:
            return False
        if abs(p[0]) + margin > fov_xy[0] * p[2] or abs(p[1]) + margin > fov_xy[1] * p[2]:
            return False
    return True


def default_scene(T_vehicle_cam: np.ndarray, arm: str | None = "reach") -> Scene:
    """The built-in scenario: seed 0 of `random_scene`, with the arm reaching into view."""
    return random_scene(np.random.default_rng(0), T_vehicle_cam, cfg=ScenarioConfig(arm=arm))
