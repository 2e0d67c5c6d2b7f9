"""Ground truth of a rendered stereo pair: poses in `cam`, per-pixel labels and depth."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from pipevision.sim.render.scene import Scene
from pipevision.transforms import frame_from_axis_and_gravity, invert_T, make_T

# Per-pixel labels of `CameraTruth.labels`.
LABEL_WATER = 0  # the ray hits nothing
LABEL_FLOOR = 1
LABEL_VEHICLE = 2
LABEL_ARM = 3  # arm links
LABEL_GRIPPER = 4  # palm and fingers
LABEL_PIPE = 10  # pipe i has label 10 + i
LABEL_BOARD = 50  # board i has label 50 + i
LABEL_CLUTTER = 100  # clutter item i (rock, cable, vehicle part) has label 100 + i

GRAVITY_WORLD = np.array([0.0, 0.0, 1.0])  # NED: gravity points down, along +z


@dataclass(frozen=True)
class CameraTruth:
    """What one camera saw, per pixel."""

    T_world_cam: np.ndarray  # (4, 4) camera pose in `world`
    labels: np.ndarray  # (H, W) int16 label per pixel centre (LABEL_*)
    depth: np.ndarray  # (H, W) float32 z of the hit in this camera's frame [m]; inf for water

    def pipe_mask(self, index: int = 0) -> np.ndarray:
        """(H, W) bool mask of pipe `index`."""
        return self.labels == LABEL_PIPE + index

    @property
    def arm_mask(self) -> np.ndarray:
        """(H, W) bool mask of the arm and gripper."""
        return (self.labels == LABEL_ARM) | (self.labels == LABEL_GRIPPER)


@dataclass(frozen=True)
class PipeTruth:
    """One pipe's true geometry in the LEFT camera frame `cam`.

    Frame `pipe`: origin at mid-pipe on the axis, x along the axis from end 0 to end 1, z along
    gravity made orthogonal to the axis, y = z cross x (docs/frames.md).
    """

    T_cam_pipe: np.ndarray  # (4, 4)
    axis_point: np.ndarray  # (3,) mid-pipe point on the axis [m]
    axis_dir: np.ndarray  # (3,) unit direction, end 0 -> end 1
    end_points: np.ndarray  # (2, 3) end-cap centres [m]
    radius: float  # [m]
    length: float  # [m]


@dataclass(frozen=True)
class Truth:
    """Ground truth of one rendered pair."""

    condition: str
    T_world_vehicle: np.ndarray  # (4, 4)
    T_world_cam: np.ndarray  # (4, 4) left camera
    T_cam_right: np.ndarray  # (4, 4) right camera pose in `cam`
    gravity_cam: np.ndarray  # (3,) unit gravity direction in `cam`
    pipes: tuple[PipeTruth, ...]
    T_cam_boards: tuple[np.ndarray, ...]  # (4, 4) each board's pose in `cam`
    left: CameraTruth
    right: CameraTruth

    def to_json(self) -> dict[str, Any]:
        """The geometric truth as plain JSON types (images and masks left out)."""

        def arr(a: np.ndarray) -> list[Any]:
            return np.asarray(a, float).tolist()

        return {
            "condition": self.condition,
            "frame": "cam (left camera optical frame, unrectified)",
            "T_world_vehicle": arr(self.T_world_vehicle),
            "T_world_cam": arr(self.T_world_cam),
            "T_cam_right": arr(self.T_cam_right),
            "gravity_cam": arr(self.gravity_cam),
            "pipes": [
                {
                    "T_cam_pipe": arr(p.T_cam_pipe),
                    "axis_point": arr(p.axis_point),
                    "axis_dir": arr(p.axis_dir),
                    "end_points": arr(p.end_points),
                    "radius": p.radius,
                    "length": p.length,
                    "pixels_left": int(self.left.pipe_mask(i).sum()),
                    "pixels_right": int(self.right.pipe_mask(i).sum()),
                }
                for i, p in enumerate(self.pipes)
            ],
            "T_cam_boards": [arr(T) for T in self.T_cam_boards],
            "arm_pixels_left": int(self.left.arm_mask.sum()),
            "arm_pixels_right": int(self.right.arm_mask.sum()),
        }


def make_truth(
    scene: Scene,
    T_world_cam: np.ndarray,
    T_world_right: np.ndarray,
    T_world_boards: list[np.ndarray],
    left: CameraTruth,
    right: CameraTruth,
    condition: str,
) -> Truth:
    """Collect the truth of a render from the scene and the two cameras' views."""
    T_cam_world = invert_T(T_world_cam)
    R = T_cam_world[:3, :3]
    g_cam = R @ GRAVITY_WORLD
    pipes = []
    for pipe in scene.pipes:
        c = R @ pipe.center_world + T_cam_world[:3, 3]
        d = R @ pipe.direction_world
        ends = np.array([pipe.end0_world, pipe.end1_world]) @ R.T + T_cam_world[:3, 3]
        T = make_T(frame_from_axis_and_gravity(d, g_cam), c)
        pipes.append(PipeTruth(T, c, d, ends, pipe.radius_m, pipe.length_m))
    return Truth(
        condition=condition,
        T_world_vehicle=scene.T_world_vehicle,
        T_world_cam=T_world_cam,
        T_cam_right=T_cam_world @ T_world_right,
        gravity_cam=g_cam,
        pipes=tuple(pipes),
        T_cam_boards=tuple(T_cam_world @ T for T in T_world_boards),
        left=left,
        right=right,
    )
