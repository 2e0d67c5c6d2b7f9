"""The seeded pool of one trial: floor, pipe, the vehicle's start pose, the sea current.

World is NED (z down); the floor is the plane z = floor depth. A survey start puts the vehicle
a few metres behind the pipe, heading roughly at it, with the pipe out of view; an "over_pipe"
start (October 2015: the vehicle was moved there by hand) puts the pipe under the gripper's
grasp posture, within a hand-placement error.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipevision.mission.conditions import MissionCondition
from pipevision.mission.trial import ScenarioRanges
from pipevision.robot import Q_ARM_GRASP, RobotModel
from pipevision.sim.render.scene import Floor, Pipe, vehicle_pose


@dataclass(frozen=True)
class TrialWorld:
    """Pool, pipe and start state of one trial."""

    floor: Floor
    pipe: Pipe  # where it lies before the grasp
    p0_ned: np.ndarray  # (3,) vehicle start position [m]
    yaw0_rad: float  # vehicle start heading [rad]
    current_ned_m_s: np.ndarray  # (3,) sea current [m/s]
    survey_goal_ned: np.ndarray  # (3,) end of the survey transect [m]

    @property
    def T_world_vehicle0(self) -> np.ndarray:
        """(4, 4) start pose of the vehicle (level)."""
        n, e, d = (float(v) for v in self.p0_ned)
        return vehicle_pose(n, e, d, self.yaw0_rad)


def draw_world(
    rng: np.random.Generator,
    condition: MissionCondition,
    ranges: ScenarioRanges | None = None,
    robot: RobotModel | None = None,
) -> TrialWorld:
    """Draw the pool of one trial from `rng` (the pipe near the world origin)."""
    r = ranges if ranges is not None else ScenarioRanges()
    floor = Floor(depth_m=r.floor_depth_m, tile_yaw_rad=float(rng.uniform(0.0, np.pi / 2)))
    heading = float(rng.uniform(-np.pi, np.pi))
    fwd = np.array([np.cos(heading), np.sin(heading), 0.0])
    side = np.array([-fwd[1], fwd[0], 0.0])
    pipe_yaw = heading + np.pi / 2 + float(rng.uniform(-r.pipe_cross_rad, r.pipe_cross_rad))
    centre = rng.uniform(-0.5, 0.5, 2)
    pipe = Pipe.lying_on_floor(
        (float(centre[0]), float(centre[1])),
        pipe_yaw,
        floor,
        length_m=r.pipe_length_m,
        radius_m=r.pipe_radius_m,
        clearance_m=r.clearance_m,
    )
    c = pipe.center_world
    speed = float(rng.uniform(0.0, r.current_max_m_s))
    a = float(rng.uniform(-np.pi, np.pi))
    current = np.array([speed * np.cos(a), speed * np.sin(a), 0.0])
    if condition.start == "over_pipe":
        robot = robot if robot is not None else RobotModel.load()
        ee_vehicle = robot.link_pose(Q_ARM_GRASP, "ee")[:3, 3]
        yaw0 = heading + float(rng.uniform(-r.over_pipe_yaw_rad, r.over_pipe_yaw_rad))
        R = vehicle_pose(0.0, 0.0, 0.0, yaw0)[:3, :3]
        err = rng.uniform(-r.over_pipe_error_m, r.over_pipe_error_m, 3) * np.array([1, 1, 0.5])
        p0 = c - R @ ee_vehicle + err
        return TrialWorld(floor, pipe, p0, yaw0, current, p0.copy())
    dist = float(rng.uniform(*r.start_distance_m))
    lateral = float(rng.uniform(-r.start_lateral_m, r.start_lateral_m))
    depth = float(rng.uniform(*r.start_depth_m))
    p0 = c - dist * fwd + lateral * side
    p0[2] = depth
    goal = p0 + (dist + 2.0) * fwd
    return TrialWorld(floor, pipe, p0, heading, current, goal)
