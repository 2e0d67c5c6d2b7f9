"""Actions: prioritized task lists, and smooth transitions between them (paper III-B7).

All the actions of a mission share one unified hierarchy: a fixed priority order of every task
any action uses (levels, highest first; tasks in one level are stacked). An action picks a
subset. Each task carries the action activation a_p(t) in [0, 1], multiplied into its own
activation: a = a_i(x) a_p (eq. 13). At an action change a_p moves from its value at that instant
to 1 (tasks of the new action) or 0 (the others) along a bell over `transition_time`, so the
TPIK output never jumps, even when the action changes again mid-transition.

`discrete=True` gives the original task priority framework instead (the PANDORA-like scheme of
`pipevision.mission.schemes`): a_p steps to its new value at the action change, and every
activation is 0 or 1 (a = 1 where a_i a_p > 0: an inequality task is a full equality task as
soon as it enters its activation zone).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from pipevision.control.icat import increasing_bell
from pipevision.control.tasks import Task, TaskContext, TaskOutput
from pipevision.control.uvms import UvmsKinematics
from pipevision.errors import ConfigError


@dataclass(frozen=True)
class Action:
    """A named subset of the unified hierarchy's tasks (by task name)."""

    name: str
    tasks: frozenset[str]

    @classmethod
    def of(cls, name: str, *tasks: str) -> Action:
        """Action named `name` made of the given task names."""
        return cls(name, frozenset(tasks))


@dataclass(frozen=True)
class Level:
    """One evaluated priority level: the stacked rows of its tasks with a_p > 0."""

    outputs: tuple[TaskOutput, ...]  # each task's output (its own activation a_i)
    J: np.ndarray  # (m, 13)
    a: np.ndarray  # (m,) a_i * a_p
    xdot: np.ndarray  # (m,)

    def as_tpik(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(J, A, xdot) for `tpik`."""
        return self.J, self.a, self.xdot


class ActionManager:
    """The unified hierarchy of a mission's actions and the time-based activation a_p."""

    def __init__(
        self,
        levels: Sequence[Sequence[Task]],
        actions: Iterable[Action],
        transition_time: float = 2.0,
        discrete: bool = False,
    ) -> None:
        self.discrete = bool(discrete)
        self.levels = tuple(tuple(level) for level in levels)
        names = [t.name for level in self.levels for t in level]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise ConfigError(f"task names must be unique in the hierarchy, repeated: {dup}")
        self.actions = {a.name: a for a in actions}
        for a in self.actions.values():
            unknown = sorted(a.tasks - set(names))
            if unknown:
                raise ConfigError(
                    f"action {a.name!r} names tasks {unknown} that are not in the hierarchy "
                    f"(known: {names})"
                )
        if not transition_time > 0.0:
            raise ConfigError(f"transition_time must be > 0 s, got {transition_time}")
        self.transition_time = float(transition_time)
        self.task_names = tuple(names)
        self.current: str | None = None
        self._t0 = -np.inf
        self._from = dict.fromkeys(names, 0.0)
        self._to = dict.fromkeys(names, 0.0)

    def set_action(self, name: str, t: float) -> None:
        """Switch to action `name` at time t [s]; a_p starts moving from its value at t."""
        if name not in self.actions:
            raise ConfigError(f"unknown action {name!r}; known: {sorted(self.actions)}")
        self._from = self.task_activations(t)
        self._to = {n: float(n in self.actions[name].tasks) for n in self.task_names}
        self._t0 = float(t)
        self.current = name

    def progress(self, t: float) -> float:
        """Bell-shaped progress in [0, 1] of the last transition at time t [s] (discrete: 1)."""
        if self.discrete or not np.isfinite(self._t0):
            return 1.0
        return float(increasing_bell(t, self._t0, self._t0 + self.transition_time))

    def task_activations(self, t: float) -> dict[str, float]:
        """a_p of every task at time t [s] (all 0 before the first action)."""
        s = self.progress(t)
        return {n: self._from[n] + (self._to[n] - self._from[n]) * s for n in self.task_names}

    def evaluate(self, kin: UvmsKinematics, ctx: TaskContext, t: float) -> list[Level]:
        """Evaluate the tasks with a_p > 0, level by level (levels with none are left out)."""
        a_p = self.task_activations(t)
        out: list[Level] = []
        for level in self.levels:
            live = [(task, a_p[task.name]) for task in level if a_p[task.name] > 0.0]
            if not live:
                continue
            outputs = tuple(task.evaluate(kin, ctx) for task, _ in live)
            a = np.concatenate([o.a * w for o, (_, w) in zip(outputs, live, strict=True)])
            if self.discrete:
                a = (a > 0.0).astype(float)
            J = np.vstack([o.J for o in outputs])
            xdot = np.concatenate([o.xdot for o in outputs])
            out.append(Level(outputs, J, a, xdot))
        return out
