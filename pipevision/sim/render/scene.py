"""What the synthetic renderer draws: floor, pipes, calibration boards, the vehicle's arm.

The world frame is NED (x north, y east, z down); the floor is the plane z = floor depth.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from pipevision.errors import ConfigError
from pipevision.pipe_spec import PIPE_LENGTH_M, PIPE_RADIUS_M
from pipevision.sim.render.materials import PipeMaterial
from pipevision.transforms import make_T, rot_y, rot_z

RGB = tuple[float, float, float]
P3 = tuple[float, float, float]
# tiles: a pool; sand: flat sand (a faint albedo ripple); ripples: sand ripples in relief (shaded)
FLOOR_KINDS = ("tiles", "sand", "ripples")


@dataclass(frozen=True)
class Floor:
    """A flat pool floor with tile grout lines, or a sandy seabed (flat, or rippled).

    Ripples are relief in the shading only (bump mapping: the normal follows the ripple slope,
    the geometry and the depth truth stay the plane); they run across the direction
    `tile_yaw_rad`, slightly sinuous, and fade out where a pixel's footprint spans a wavelength.
    """

    depth_m: float = 4.0  # z of the floor plane in `world` (NED) [m]
    kind: str = "tiles"  # "tiles", "sand" or "ripples" (FLOOR_KINDS)
    tile_m: float = 0.25  # tile pitch [m]
    grout_m: float = 0.008  # grout line width [m]
    tile_rgb: RGB = (0.62, 0.74, 0.78)  # tile albedo
    grout_rgb: RGB = (0.22, 0.26, 0.28)  # grout albedo
    sand_rgb: RGB = (0.62, 0.57, 0.42)  # sand albedo
    tile_yaw_rad: float = 0.0  # rotation of the tile grid (or the ripples) about world z [rad]
    ripple_m: float = 0.11  # sand ripple wavelength ("ripples") [m]
    ripple_height_m: float = 0.01  # sand ripple amplitude, crest to mean ("ripples") [m]

    def __post_init__(self) -> None:
        if self.kind not in FLOOR_KINDS:
            raise ConfigError(f"floor kind {self.kind!r} unknown; expected one of {FLOOR_KINDS}")


@dataclass(frozen=True)
class Pipe:
    """A closed cylinder: its axis from `end0_world` to `end1_world`, end caps included."""

    end0_world: tuple[float, float, float]  # one terminal (end cap centre) in `world` [m]
    end1_world: tuple[float, float, float]  # the other terminal in `world` [m]
    radius_m: float = PIPE_RADIUS_M  # outer radius [m]
    rgb: RGB = (0.85, 0.62, 0.04)  # albedo (yellow; materials.PIPE_COLOURS names others)
    material: PipeMaterial = PipeMaterial()  # gloss, faded paint, fouling (default: matte)

    @property
    def length_m(self) -> float:
        """Length between the end-cap centres [m]."""
        return float(np.linalg.norm(np.subtract(self.end1_world, self.end0_world)))

    @property
    def center_world(self) -> np.ndarray:
        """(3,) mid-pipe point on the axis in `world` [m]."""
        return (np.asarray(self.end0_world) + np.asarray(self.end1_world)) / 2.0

    @property
    def direction_world(self) -> np.ndarray:
        """(3,) unit axis direction from end0 to end1 in `world`."""
        d = np.subtract(self.end1_world, self.end0_world)
        return d / np.linalg.norm(d)

    @staticmethod
    def lying_on_floor(
        center_xy: tuple[float, float],
        yaw_rad: float,
        floor: Floor,
        *,
        length_m: float = PIPE_LENGTH_M,
        radius_m: float = PIPE_RADIUS_M,
        clearance_m: float = 0.03,
        pitch_rad: float = 0.0,
    ) -> Pipe:
        """A pipe resting a few cm above the floor (on supports), axis at `yaw_rad` from north."""
        z = floor.depth_m - radius_m - clearance_m
        d = rot_z(yaw_rad) @ rot_y(pitch_rad) @ np.array([1.0, 0.0, 0.0])
        c = np.array([center_xy[0], center_xy[1], z])
        e0, e1 = c - d * length_m / 2, c + d * length_m / 2
        return Pipe((e0[0], e0[1], e0[2]), (e1[0], e1[1], e1[2]), radius_m=radius_m)


@dataclass(frozen=True)
class Rock:
    """A boulder half sunk in the floor: a lumpy ellipsoid (faceted, as rocks are)."""

    center_world: P3  # centre of the ellipsoid in `world` [m] (below the floor: partly buried)
    size_m: P3  # semi-axes before the yaw: x, y, z (vertical) [m]
    yaw_rad: float = 0.0  # rotation about world z [rad]
    roughness: float = 0.25  # relative amplitude of the lumps (0: a smooth ellipsoid)
    seed: int = 0  # seed of the lumps
    rgb: RGB = (0.30, 0.28, 0.25)  # albedo


@dataclass(frozen=True)
class Cable:
    """A cable or rope: a thin tube along a polyline (much thinner than a pipe)."""

    points_world: tuple[P3, ...]  # (K >= 2) polyline of the tube's centre line in `world` [m]
    radius_m: float = 0.008  # tube radius [m]
    rgb: RGB = (0.75, 0.55, 0.08)  # albedo (polypropylene rope yellow)


@dataclass(frozen=True)
class Part:
    """A part of a vehicle lying on the floor (a frame, a float, a housing): a box."""

    size_m: P3  # box edge lengths along its own x, y, z [m]
    T_world_part: np.ndarray = field(default_factory=lambda: np.eye(4))  # (4, 4) box centre
    rgb: RGB = (0.55, 0.56, 0.57)  # albedo


Clutter = Rock | Cable | Part


@dataclass(frozen=True)
class Board:
    """A checkerboard target fixed to a robot link (or to the world when `link` is None).

    The board frame has its origin at the first inner corner, x along the `cols` inner corners,
    y along the `rows`, z into the board (the printed side faces -z), as OpenCV's object points
    ``(i * square_m, j * square_m, 0)``.
    """

    cols: int = 8  # inner corners along x
    rows: int = 6  # inner corners along y
    square_m: float = 0.04  # square side [m]
    T_link_board: np.ndarray = field(default_factory=lambda: np.eye(4))  # (4, 4) board in link
    link: str | None = "ee"  # robot link carrying the board (None: T_link_board is T_world_board)
    margin_squares: float = 0.6  # white border around the squares [squares]

    def object_points(self) -> np.ndarray:
        """(cols * rows, 3) inner corners in the board frame [m], x fastest (OpenCV order)."""
        j, i = np.mgrid[0 : self.rows, 0 : self.cols]
        return np.column_stack(
            [i.ravel() * self.square_m, j.ravel() * self.square_m, np.zeros(i.size)]
        )


@dataclass(frozen=True)
class Scene:
    """Everything in view: floor, pipes, boards, and the vehicle with its arm."""

    floor: Floor = field(default_factory=Floor)
    pipes: tuple[Pipe, ...] = ()
    boards: tuple[Board, ...] = ()
    T_world_vehicle: np.ndarray = field(default_factory=lambda: np.eye(4))  # (4, 4) vehicle pose
    q_arm: np.ndarray | None = None  # (7,) arm joint state [rad]; None: no arm drawn
    q_fingers: float = 0.0  # finger closure [rad] (0 open)
    # The hull lies behind the cameras' lens plane (tests/test_robot.py): off, it costs rays only.
    draw_vehicle: bool = False  # put the vehicle hull's solids in the scene
    clutter: tuple[Clutter, ...] = ()  # pipe-free objects: rocks, cables and ropes, vehicle parts


def vehicle_pose(north: float, east: float, depth: float, yaw_rad: float) -> np.ndarray:
    """(4, 4) T_world_vehicle of a level vehicle at a position (NED) [m] and heading [rad]."""
    return make_T(rot_z(yaw_rad), (north, east, depth))
