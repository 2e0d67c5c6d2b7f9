"""Kinematic control layer: the two parallel TPIKs of paper III-B9, each at its own rate.

TPIK 1 puts the underactuation task (III-B8) on top with the non-actuated DOFs active and keeps
the vehicle part v_ref of its output. TPIK 2 puts the same task on top with every vehicle DOF
active, so the measured vehicle velocity is imposed and only the arm is optimized; it keeps the
arm part qdot_ref. Both solve the action hierarchy below, then the final level (I, I, 0).

Two variants for the schemes of `pipevision.mission.schemes`:
- `KclConfig.single_tpik`: TPIK 1 alone, every arm period, gives both references: the arm part
  of its output assumes the vehicle follows its reference (no optimization on the measured
  vehicle velocity).
- `step(..., hold_vehicle=True)`: TPIK 1 puts the vehicle position and heading tasks right
  below the underactuation task, so the vehicle only keeps its station while TPIK 2 moves the
  arm (the RAUVI-like sequence).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from pipevision.control.action import ActionManager, Level
from pipevision.control.icat import tpik
from pipevision.control.tasks import TaskContext
from pipevision.control.tasks_vehicle import UnderactuationTask
from pipevision.control.uvms import N_ARM, N_DOF, N_VEHICLE, UvmsKinematics, UvmsModel
from pipevision.errors import ConfigError

_FINAL = (np.eye(N_DOF), np.ones(N_DOF), np.zeros(N_DOF))


@dataclass(frozen=True)
class KclConfig:
    """Settings of the kinematic control layer."""

    non_actuated: tuple[bool, ...] = (False, False, False, True, True, False)  # roll, pitch
    v_max: tuple[float, ...] = (0.3, 0.3, 0.2, 0.2, 0.2, 0.2)  # vehicle Sat limits [m/s, rad/s]
    qdot_scale: float = 1.0  # fraction of the URDF joint velocity limits Sat allows
    saturate: bool = True  # apply Sat in both TPIKs
    lam: float = 1e-4  # iCAT regularization lambda
    threshold: float = 0.01  # iCAT regularization threshold (delta)
    eta: float = 10.0  # iCAT weight of the higher-priority term
    vehicle_period: float = 0.1  # TPIK 1 period [s] (the vehicle DCL rate)
    arm_period: float = 0.02  # TPIK 2 period [s] (the arm control rate)
    single_tpik: bool = False  # one TPIK (TPIK 1, at the arm rate) for both references


@dataclass(frozen=True)
class KclOutput:
    """The references the layer hands to the dynamic control layers."""

    t: float  # time of this output [s]
    v_ref: np.ndarray  # (6,) vehicle reference [m/s, rad/s], measured values where non-actuated
    qdot_ref: np.ndarray  # (7,) arm joint reference [rad/s]
    rho_vehicle: np.ndarray  # (13,) last TPIK 1 solution [q_dot; v]
    rho_arm: np.ndarray  # (13,) last TPIK 2 solution [q_dot; v]
    vehicle_updated: bool  # TPIK 1 ran at this step
    arm_updated: bool  # TPIK 2 ran at this step


class KinematicControl:
    """TPIK 1 (vehicle reference) and TPIK 2 (arm reference) over one action hierarchy."""

    def __init__(
        self, model: UvmsModel, actions: ActionManager, config: KclConfig | None = None
    ) -> None:
        config = config if config is not None else KclConfig()
        if len(config.non_actuated) != N_VEHICLE or len(config.v_max) != N_VEHICLE:
            raise ConfigError(
                f"non_actuated and v_max need {N_VEHICLE} entries (surge, sway, heave, roll, "
                f"pitch, yaw), got {len(config.non_actuated)} and {len(config.v_max)}"
            )
        self.model = model
        self.actions = actions
        self.config = config
        self.underactuation_vehicle = UnderactuationTask(tuple(config.non_actuated))  # TPIK 1
        self.underactuation_arm = UnderactuationTask((True,) * N_VEHICLE)  # TPIK 2
        qdot_max = np.asarray(model.qdot_max, dtype=float) * config.qdot_scale
        v_max = np.where(config.non_actuated, np.inf, np.asarray(config.v_max, dtype=float))
        self.limits_vehicle = np.concatenate([qdot_max, v_max])  # imposed DOFs: no limit
        self.limits_arm = np.concatenate([qdot_max, np.full(N_VEHICLE, np.inf)])
        self._hold_tasks = [
            task
            for level in actions.levels
            for task in level
            if task.name in ("vehicle_position", "vehicle_heading")
        ]
        self.n_solves = 0  # TPIK solves so far
        self._last: KclOutput | None = None
        self._t_vehicle = -np.inf
        self._t_arm = -np.inf

    def _solve(
        self,
        top: UnderactuationTask,
        levels: list[Level],
        kin: UvmsKinematics,
        ctx: TaskContext,
        limits: np.ndarray,
    ) -> np.ndarray:
        u = top.evaluate(kin, ctx)
        self.n_solves += 1
        hierarchy = [(u.J, u.a, u.xdot)] + [lv.as_tpik() for lv in levels]
        c = self.config
        return tpik(
            hierarchy + [_FINAL],
            N_DOF,
            lam=c.lam,
            threshold=c.threshold,
            eta=c.eta,
            limits=limits if c.saturate else None,
        )

    def tpik_vehicle(
        self, kin: UvmsKinematics, ctx: TaskContext, levels: list[Level]
    ) -> np.ndarray:
        """TPIK 1 (13,): non-actuated vehicle DOFs imposed at their measured velocity."""
        return self._solve(self.underactuation_vehicle, levels, kin, ctx, self.limits_vehicle)

    def hold_level(self, kin: UvmsKinematics, ctx: TaskContext) -> Level:
        """The vehicle position and heading tasks as one fully active level (station keeping)."""
        outputs = tuple(task.evaluate(kin, ctx) for task in self._hold_tasks)
        if not outputs:
            raise ConfigError(
                "hold_vehicle needs the tasks 'vehicle_position' and 'vehicle_heading' in the "
                "hierarchy; use the MARIS hierarchy (maris_actions)"
            )
        cat = np.concatenate
        return Level(
            outputs,
            np.vstack([o.J for o in outputs]),
            cat([o.a for o in outputs]),
            cat([o.xdot for o in outputs]),
        )

    def tpik_arm(self, kin: UvmsKinematics, ctx: TaskContext, levels: list[Level]) -> np.ndarray:
        """TPIK 2 (13,): the whole measured vehicle velocity imposed, only the arm optimized."""
        return self._solve(self.underactuation_arm, levels, kin, ctx, self.limits_arm)

    def reset(self) -> None:
        """Forget the previous outputs: both TPIKs run at the next step."""
        self._last = None
        self._t_vehicle = -np.inf
        self._t_arm = -np.inf

    def step(
        self, c: np.ndarray, ctx: TaskContext, t: float, hold_vehicle: bool = False
    ) -> KclOutput:
        """Run whichever TPIK is due at time t [s] and return the current references.

        Args:
            c: (14,) configuration (vehicle pose and arm angles, measured).
            ctx: goals and the measured vehicle velocity.
            t: time [s]; TPIK 1 runs every `vehicle_period`, TPIK 2 every `arm_period`; the
                last reference of the one not due is held. With `single_tpik`, TPIK 1 runs
                every `arm_period` and gives both references.
            hold_vehicle: TPIK 1 keeps the vehicle at its position and heading goals (above
                every action task), the arm alone moves.
        """
        cfg, last = self.config, self._last
        v_period = cfg.arm_period if cfg.single_tpik else cfg.vehicle_period
        due_v = last is None or t >= self._t_vehicle + v_period - 1e-9
        due_a = last is None or t >= self._t_arm + cfg.arm_period - 1e-9
        if last is not None and not (due_v or due_a):
            return replace(last, t=float(t), vehicle_updated=False, arm_updated=False)
        kin = self.model.kinematics(c)
        levels = self.actions.evaluate(kin, ctx, t)
        if last is None or due_v:
            top = [self.hold_level(kin, ctx)] if hold_vehicle else []
            rho_v = self.tpik_vehicle(kin, ctx, top + levels)
            v_ref = rho_v[N_ARM:].copy()
            imposed = np.asarray(cfg.non_actuated, dtype=bool)
            v_ref[imposed] = np.asarray(ctx.v_measured, dtype=float)[imposed]  # discarded
            self._t_vehicle = float(t)
        else:
            rho_v, v_ref = last.rho_vehicle, last.v_ref
        if cfg.single_tpik:
            rho_a = rho_v  # the arm part of the one TPIK: the vehicle assumed to follow v_ref
            due_a = due_v
            self._t_arm = self._t_vehicle
        elif last is None or due_a:
            rho_a = self.tpik_arm(kin, ctx, levels)
            self._t_arm = float(t)
        else:
            rho_a = last.rho_arm
        out = KclOutput(float(t), v_ref, rho_a[:N_ARM].copy(), rho_v, rho_a, due_v, due_a)
        self._last = out
        return out
