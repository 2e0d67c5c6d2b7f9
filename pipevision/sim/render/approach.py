"""A camera approaching a pipe: a seeded sequence of scenes for the tracking tests and benchmark.

The vehicle starts where `random_scene` puts it (the pipe in view) and moves by the same small
step every frame, in the LEFT camera frame `cam`: a translation of `step_m` along a fixed
direction (mostly towards the floor, partly sideways) and a rotation of `step_deg` about a
fixed axis (mostly yaw). The arm is stowed in the first frames and reaches into the view in
the frames `arm_in_view` selects, every joint turning by `arm_step_rad` per frame (a moving
arm, as in every grasp; 0: still); `pipe=False` gives the same camera path without the pipe
(for false-track tests).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import cv2
import numpy as np

from pipevision.sim.render.scenario import ARM_POSTURES, ScenarioConfig, random_scene
from pipevision.sim.render.scene import Scene
from pipevision.transforms import invert_T, make_T


@dataclass(frozen=True)
class ApproachConfig:
    """The camera path of an approach."""

    n_frames: int = 40  # frames in the sequence
    step_m: float = 0.01  # camera translation per frame [m]
    step_deg: float = 0.2  # camera rotation per frame [deg]
    direction_cam: tuple[float, float, float] = (0.35, 0.15, 1.0)  # translation direction in `cam`
    axis_cam: tuple[float, float, float] = (0.2, 1.0, 0.3)  # rotation axis in `cam`
    arm_from: float = 0.5  # the arm reaches into view from this fraction of the frames on
    period_s: float = 1.0 / 15.0  # time between frames [s]
    range_m: tuple[float, float] = (1.3, 1.8)  # first frame: camera-to-pipe-centre distance [m]
    arm_step_rad: float = 0.0  # every arm joint turns by this per frame [rad] (0: the arm still)


def approach_scenes(
    T_vehicle_cam: np.ndarray,
    seed: int = 0,
    cfg: ApproachConfig | None = None,
    pipe: bool = True,
) -> list[Scene]:
    """The scenes of one approach (see the module docstring).

    Args:
        T_vehicle_cam: (4, 4) left camera pose in the vehicle frame.
        seed: the first frame's scene (`random_scene` with this seed).
        cfg: the camera path.
        pipe: False drops the pipe from every scene (the same floor and path).

    Returns:
        `cfg.n_frames` scenes; frame i's camera is T_world_cam_0 @ step^i.
    """
    cfg = cfg or ApproachConfig()
    first = random_scene(
        np.random.default_rng(seed), T_vehicle_cam, cfg=ScenarioConfig(range_m=cfg.range_m)
    )
    d = np.asarray(cfg.direction_cam, float)
    w = np.asarray(cfg.axis_cam, float)
    rvec = np.radians(cfg.step_deg) * w / np.linalg.norm(w)
    T_step = make_T(np.asarray(cv2.Rodrigues(rvec)[0]), cfg.step_m * d / np.linalg.norm(d))
    T_cam_vehicle = invert_T(T_vehicle_cam)
    T_world_cam = first.T_world_vehicle @ T_vehicle_cam
    scenes = []
    i_arm = int(round(cfg.arm_from * cfg.n_frames))
    for i in range(cfg.n_frames):
        q = np.array(ARM_POSTURES["reach" if i >= i_arm else "stowed"]) + cfg.arm_step_rad * i
        scenes.append(
            dataclasses.replace(
                first,
                pipes=first.pipes if pipe else (),
                T_world_vehicle=T_world_cam @ T_cam_vehicle,
                q_arm=q,
            )
        )
        T_world_cam = T_world_cam @ T_step
    return scenes
