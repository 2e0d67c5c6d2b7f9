"""The experimental conditions of the paper's Table I, as switches of the simulated mission.

Each condition says what the water looks like (a renderer condition), which sensors the vehicle
has, whether the arm compensates the measured vehicle velocity (paper III-B9), whether that
feedback is low-pass filtered at 50 rad/s (VI-D) and whether the vehicle is driven by TPIK 1 or
held by a "pilot" (October 2015: the vehicle was moved by hand over the pipe and only the arm
was controlled, VI-B). Nothing else differs between conditions: the outcomes follow from these.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from pipevision.errors import ConfigError

START_KINDS = ("survey", "over_pipe")


@dataclass(frozen=True)
class MissionCondition:
    """One campaign condition (a row of Table I, or the paper's lesson on noisy feedback)."""

    name: str  # identifier used on the command line and in the CSV
    water: str  # renderer water condition: clear, night, slightly_turbid, very_turbid
    dvl: bool  # the DVL is integrated (velocity over ground measured)
    compensation: bool  # TPIK 2 imposes the measured vehicle velocity (III-B9)
    feedback_filter: bool  # 50 rad/s first-order filter on the velocity feedback (VI-D)
    vehicle_controlled: bool  # TPIK 1 drives the vehicle; False: a pilot holds it (zero ref)
    start: str  # "survey": transect towards the pipe; "over_pipe": placed above it by hand
    paper: str  # what the paper reports for it

    def __post_init__(self) -> None:
        """Check the start kind."""
        if self.start not in START_KINDS:
            raise ConfigError(f"start must be one of {START_KINDS}, got {self.start!r}")


CONDITIONS: dict[str, MissionCondition] = {
    c.name: c
    for c in (
        MissionCondition(
            "bad_visibility_manual",
            water="very_turbid",
            dvl=False,
            compensation=False,
            feedback_filter=True,
            vehicle_controlled=False,
            start="over_pipe",
            paper="Oct 2015: very turbid pool (Fig. 13d), vehicle moved by hand, 4/16 (25 %)",
        ),
        MissionCondition(
            "no_dvl_no_compensation",
            water="clear",
            dvl=False,
            compensation=False,
            feedback_filter=True,
            vehicle_controlled=True,
            start="survey",
            paper="Dec 2015: clean pool, no DVL so no compensation, 4/13 (30.7 %)",
        ),
        MissionCondition(
            "dvl_filtered_compensation",
            water="clear",
            dvl=True,
            compensation=True,
            feedback_filter=True,
            vehicle_controlled=True,
            start="survey",
            paper="Apr 2016: DVL, 50 rad/s filter, compensation, 12/17 (70.5 %)",
        ),
        MissionCondition(
            "dvl_unfiltered_compensation",
            water="clear",
            dvl=True,
            compensation=True,
            feedback_filter=False,
            vehicle_controlled=True,
            start="survey",
            paper="Apr 2016 before the filter: unfiltered feedback, arm oscillates (Fig. 17)",
        ),
    )
}
#: The condition of `pipevision demo` and the default of `pipevision sim trial`.
DEFAULT_CONDITION = "dvl_filtered_compensation"


def get_condition(name: str | MissionCondition) -> MissionCondition:
    """The condition called `name` (a `MissionCondition` is returned as is)."""
    if isinstance(name, MissionCondition):
        return name
    try:
        return CONDITIONS[name]
    except KeyError as err:
        raise ConfigError(
            f"unknown mission condition {name!r}; expected one of {sorted(CONDITIONS)}"
        ) from err


def started(name: str, start: str | None) -> str | MissionCondition:
    """The condition `name` started as `start` says ("survey" or "over_pipe"; None: its own).

    Returns the name itself when the start is the condition's own, else the changed condition
    renamed NAME_START (so trial rows tell them apart).
    """
    cond = get_condition(name)
    if start is None or start == cond.start:
        return name
    return dataclasses.replace(cond, name=f"{cond.name}_{start}", start=start)
