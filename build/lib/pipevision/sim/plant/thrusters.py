"""Eight thrusters of an R2-class ROV: geometry, saturation, dead band, first-order response.

Four horizontal thrusters at the corners, vectored at 45 degrees, give surge, sway and yaw; four
vertical ones give heave (and could give roll and pitch, which MARIS left passive). Thrust is in
newtons, positive along the thruster's direction. A command is first saturated to
[-max_reverse_thrust_N, max_thrust_N]; then a stopped thruster ignores any command smaller in
magnitude than `dead_band_N` (below a minimum propeller speed the motor does not turn: static
friction of motor and shaft seal, cogging), while a running one keeps turning down to the
smaller stop band `stop_band_ratio * dead_band_N` (static friction exceeds dynamic friction).
Above the band the thrust follows the command. A regulator hovering near the threshold thus
drives the thrust in bursts (stick-slip): the "poor performance of the thrusters near zero
velocity" of paper section VI-C. The produced thrust follows the shaped command with a
first-order lag, discretised exactly for a command held over the step.
"""

from __future__ import annotations

import math

import numpy as np

from pipevision.vehicle_params import ThrusterParams, configuration_matrix


def shape_command(
    f_cmd: np.ndarray, params: ThrusterParams, running: np.ndarray | None = None
) -> np.ndarray:
    """(n,) thrust the thrusters settle to for command `f_cmd` (n,) [N]: saturation, dead band.

    Args:
        f_cmd: (n,) thrust commands [N].
        params: limits and bands.
        running: (n,) bool, thrusters turning before this command (their threshold is the
            stop band, not the dead band); default none running.
    """
    f = np.minimum(np.maximum(f_cmd, -params.max_reverse_thrust_N), params.max_thrust_N)
    if running is None:
        band: np.ndarray | float = params.dead_band_N
    else:
        band = np.where(running, params.stop_band_N, params.dead_band_N)
    return np.where(np.abs(f) < band, 0.0, f)


class Thrusters:
    """The thruster set: shaped commands, first-order thrust response, body wrench."""

    def __init__(self, params: ThrusterParams | None = None) -> None:
        """Start with all thrusters idle."""
        self.params = params if params is not None else ThrusterParams()
        self.B = configuration_matrix(self.params)
        n = self.params.count
        self.command_N = np.zeros(n)  # last command, before shaping
        self.target_N = np.zeros(n)  # shaped command the thrust converges to
        self.thrust_N = np.zeros(n)  # produced thrust
        self._alpha_dt = (-1.0, 1.0)  # (dt, 1 - exp(-dt / tau)) cache

    def command(self, f_cmd: np.ndarray) -> None:
        """Set the thrust command (n,) [N]; it is saturated and passed through the dead band."""
        self.command_N = np.asarray(f_cmd, dtype=float)
        self.target_N = shape_command(self.command_N, self.params, self.target_N != 0.0)

    def step(self, dt: float) -> np.ndarray:
        """Advance the first-order response by `dt` [s]; return the (n,) produced thrust [N]."""
        if dt != self._alpha_dt[0]:
            tau = self.params.time_constant_s
            self._alpha_dt = (dt, 1.0 if tau == 0 else 1.0 - math.exp(-dt / tau))
        self.thrust_N = self.thrust_N + self._alpha_dt[1] * (self.target_N - self.thrust_N)
        return self.thrust_N

    def wrench_body(self) -> np.ndarray:
        """(6,) generalised force [N, N m] of the produced thrust, in the body frame."""
        return self.B @ self.thrust_N

    def reset(self) -> None:
        """Idle all thrusters."""
        n = self.params.count
        self.command_N, self.target_N, self.thrust_N = np.zeros(n), np.zeros(n), np.zeros(n)
