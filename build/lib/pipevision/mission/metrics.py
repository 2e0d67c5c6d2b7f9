"""What a trial measures about itself while it runs, and the `TrialResult` it ends with."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from pipevision.mission.trial import TrialResult

if TYPE_CHECKING:
    from pipevision.mission.supervisor import MissionSupervisor

_GRASP_PHASES = ("station", "approach", "closing")


def ee_axis_error(
    T_world_ee: np.ndarray, T_world_pipe: np.ndarray, length_m: float
) -> tuple[float, float]:
    """(distance [m] of the ee origin from the pipe's axis segment, angle [rad] of ee y to it)."""
    c, d = T_world_pipe[:3, 3], T_world_pipe[:3, 0]
    p = T_world_ee[:3, 3]
    s = float(np.clip((p - c) @ d, -length_m / 2, length_m / 2))
    dist = float(np.linalg.norm(p - (c + s * d)))
    angle = float(np.arccos(min(1.0, abs(float(T_world_ee[:3, 1] @ d)))))
    return dist, angle


class TrialMetrics:
    """Accumulates detection counts, reference jitter and velocity tracking over a trial.

    Also, over the whole trial: the largest step of the arm references within `window_s` after
    an action change (the discontinuity a non-smooth transition makes), and the time some
    joint spends within `limit_margin_rad` of its limit.
    """

    def __init__(self, window_s: float = 2.0, limit_margin_rad: float = 0.01) -> None:
        self.window_s = window_s
        self.limit_margin_rad = limit_margin_rad
        self._t_action = -math.inf
        self._t_prev = 0.0
        self._q_ref_prev: np.ndarray | None = None
        self.transition_step = math.nan
        self.joint_limit_s = 0.0
        self.n_pairs = 0
        self.n_valid = 0
        self._dq2: list[float] = []
        self._dw2: list[float] = []
        self._ev2: list[float] = []
        self._prev: tuple[np.ndarray, np.ndarray] | None = None
        self.ee_error_m = math.nan
        self.ee_angle_rad = math.nan

    def pair(self, valid: bool) -> None:
        """Count one processed stereo pair."""
        self.n_pairs += 1
        self.n_valid += int(valid)

    def control(
        self,
        phase: str,
        qdot_ref: np.ndarray,
        nu_feedback: np.ndarray,
        nu_true: np.ndarray,
        v_cmd: np.ndarray,
    ) -> None:
        """Record one control step (only the approach and closing phases count)."""
        if phase not in _GRASP_PHASES:
            self._prev = None
            return
        if self._prev is not None:
            dq, dw = qdot_ref - self._prev[0], nu_feedback[3:] - self._prev[1]
            self._dq2.append(float(dq @ dq))
            self._dw2.append(float(dw @ dw))
        ev = nu_true[:3] - v_cmd[:3]
        self._ev2.append(float(ev @ ev))
        self._prev = (qdot_ref.copy(), nu_feedback[3:].copy())

    def action_changed(self, t: float) -> None:
        """An action change at time t [s] (the first action of the trial does not count)."""
        if self._q_ref_prev is not None:
            self._t_action = t

    def arm(
        self, t: float, qdot_ref: np.ndarray, q: np.ndarray, limits: tuple[np.ndarray, np.ndarray]
    ) -> None:
        """Record one step's arm reference and joint angles (every phase), dt = one step."""
        prev, self._q_ref_prev = self._q_ref_prev, qdot_ref.copy()
        if prev is not None:
            dt = t - self._t_prev
            near = np.any(q <= limits[0] + self.limit_margin_rad) or np.any(
                q >= limits[1] - self.limit_margin_rad
            )
            self.joint_limit_s += dt * bool(near)
            if t - self._t_action <= self.window_s:
                jump = float(np.max(np.abs(qdot_ref - prev)))
                if not jump <= self.transition_step:  # NaN at first
                    self.transition_step = jump
        self._t_prev = t

    def at_closure(self, error_m: float, angle_rad: float) -> None:
        """The true ee-to-axis error when the approach ended."""
        self.ee_error_m, self.ee_angle_rad = error_m, angle_rad

    @staticmethod
    def _rms(v: list[float]) -> float:
        return math.sqrt(sum(v) / len(v)) if v else math.nan

    def result(
        self,
        condition: str,
        seed: int,
        sup: MissionSupervisor,
        final_m: float,
        wall_s: float,
        recording: str,
        scheme: str = "icat",
    ) -> TrialResult:
        """The trial's result from the supervisor's times and these metrics."""
        return TrialResult(
            condition=condition,
            seed=seed,
            success=bool(sup.success),
            reason=sup.reason,
            t_detected_s=float(sup.t_detected),
            t_close_s=float(sup.t_close),
            t_grasped_s=float(sup.t_grasped),
            t_end_s=float(sup.t_end),
            ee_error_m=self.ee_error_m,
            ee_angle_rad=self.ee_angle_rad,
            ee_error_final_m=final_m,
            detection_rate=self.n_valid / self.n_pairs if self.n_pairs else 0.0,
            n_pairs=self.n_pairs,
            qdot_ref_jitter=self._rms(self._dq2),
            nu_feedback_jitter=self._rms(self._dw2),
            vehicle_speed_error=self._rms(self._ev2),
            wall_s=wall_s,
            recording=recording,
            scheme=scheme,
            transition_step=self.transition_step,
            joint_limit_s=self.joint_limit_s,
        )
