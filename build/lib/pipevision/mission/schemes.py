"""Control schemes of a trial: iCAT and three of the related works the paper argues against.

The paper (section I) claims four advantages of iCAT; each scheme here removes one of them, on
the same tasks, plant, perception and supervisor:

- ``icat``: the MARIS controller: bell-shaped activations, smooth action transitions, TPIK 1 for
  the vehicle and TPIK 2 for the arm on the measured vehicle velocity (III-B9).
- ``sequential`` (RAUVI-like): no coordinated motion. After the detection the vehicle alone
  brings itself to a station over the pipe (the pose from which the arm in its grasp shape
  reaches the grasp goal), the arm stowed; once the station holds for `settle_s`, the arm alone
  moves while TPIK 1 keeps the vehicle on the station (position and heading above every action
  task).
- ``no_activations`` (PANDORA-like): the original task priority framework: equality tasks only.
  Activations are 0 or 1 (an inequality task is a full equality task inside its activation
  zone) and action changes are steps; so that the safety tasks switching on and off do not
  disturb the end-effector, the ee position and orientation tasks go to the top of the
  hierarchy (below the physical underactuation task), joint limits and the other safety tasks
  below them.
- ``single_tpik``: one TPIK for the arm and the vehicle together (TPIK 1, every arm period); its
  arm part assumes the vehicle follows its reference: no second optimization on the measured
  vehicle velocity.
"""

from __future__ import annotations

import numpy as np

from pipevision.control import Action, ActionManager
from pipevision.errors import ConfigError
from pipevision.transforms import rot_z

SCHEMES = ("icat", "sequential", "no_activations", "single_tpik")

#: The sequential scheme's first stage: the vehicle goes to its station, the arm stays stowed.
STATION = Action.of(
    "station",
    "joint_limits",
    "horizontal_attitude",
    "vehicle_position",
    "vehicle_heading",
    "arm_stow",
)

#: Tasks that go on top of the hierarchy in the no_activations scheme, in this order.
EE_FIRST = ("ee_position", "ee_orientation")


def check_scheme(scheme: str) -> str:
    """Return `scheme` if it is one of `SCHEMES`.

    Raises:
        ConfigError: naming the known schemes otherwise.
    """
    if scheme not in SCHEMES:
        raise ConfigError(f"unknown control scheme {scheme!r}; expected one of {SCHEMES}")
    return scheme


def scheme_actions(base: ActionManager, scheme: str) -> ActionManager:
    """The mission's actions as `scheme` runs them.

    Args:
        base: the mission's hierarchy and actions (`mission_actions`).
        scheme: one of `SCHEMES`.

    Returns:
        `base` for icat and single_tpik; with the `STATION` action for sequential; for
        no_activations the ee tasks moved to the top and discrete activations.
    """
    check_scheme(scheme)
    actions = tuple(base.actions.values())
    if scheme == "sequential":
        return ActionManager(base.levels, (*actions, STATION), base.transition_time)
    if scheme == "no_activations":
        top = [[t for t in lv if t.name == name] for name in EE_FIRST for lv in base.levels]
        rest = [[t for t in lv if t.name not in EE_FIRST] for lv in base.levels]
        levels = [lv for lv in top + rest if lv]
        return ActionManager(levels, actions, base.transition_time, discrete=True)
    return base


def station_goal(
    T_world_grasp: np.ndarray, T_vehicle_ee_grasp: np.ndarray
) -> tuple[np.ndarray, float]:
    """The vehicle station over the pipe: from it the arm in its grasp shape reaches the goal.

    Args:
        T_world_grasp: (4, 4) grasp goal of the end-effector (world, NED).
        T_vehicle_ee_grasp: (4, 4) the ee in the vehicle frame with the arm in its grasp shape.

    Returns:
        (p_world_vehicle (3,) [m], heading [rad]): the level vehicle pose whose yaw best aligns
        the ee with the goal and which puts the ee origin on the goal's.
    """
    R = T_world_grasp[:3, :3] @ T_vehicle_ee_grasp[:3, :3].T  # the vehicle attitude it asks for
    yaw = float(np.arctan2(R[1, 0], R[0, 0]))
    return T_world_grasp[:3, 3] - rot_z(yaw) @ T_vehicle_ee_grasp[:3, 3], yaw
