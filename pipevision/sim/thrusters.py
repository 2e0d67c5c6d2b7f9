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
from dataclasses import dataclass

import numpy as np

from pipevision.errors import ConfigError

Vec3 = tuple[float, float, float]
_C45 = math.sqrt(0.5)

# Horizontal thrusters at (+-0.45, +-0.30, 0) m, vertical at (+-0.40, +-0.35, 0) m in the body
# frame (x forward, y starboard, z down); a 1.3 x 0.9 x 1.0 m frame. Assumed, not measured.
_POSITIONS: tuple[Vec3, ...] = (
    (0.45, 0.30, 0.0), (0.45, -0.30, 0.0), (-0.45, 0.30, 0.0), (-0.45, -0.30, 0.0),
    (0.40, 0.35, 0.0), (0.40, -0.35, 0.0), (-0.40, 0.35, 0.0), (-0.40, -0.35, 0.0),
)  # fmt: skip
_DIRECTIONS: tuple[Vec3, ...] = (
    (_C45, -_C45, 0.0), (_C45, _C45, 0.0), (_C45, _C45, 0.0), (_C45, -_C45, 0.0),
    (0.0, 0.0, 1.0), (0.0, 0.0, 1.0), (0.0, 0.0, 1.0), (0.0, 0.0, 1.0),
)  # fmt: skip
_NAMES = ("h_fs", "h_fp", "h_as", "h_ap", "v_fs", "v_fp", "v_as", "v_ap")


@dataclass(frozen=True)
class ThrusterParams:
    """Geometry and actuator limits of the thrusters (defaults: an assumed R2-like layout)."""

    positions_body_m: tuple[Vec3, ...] = _POSITIONS  # thruster centres in the body frame
    directions_body: tuple[Vec3, ...] = _DIRECTIONS  # unit thrust directions (+ command)
    names: tuple[str, ...] = _NAMES  # h/v, fore/aft, starboard/port
    max_thrust_N: float = 100.0  # forward saturation, per thruster (assumed, ~10 kgf)
    max_reverse_thrust_N: float = 100.0  # reverse saturation (magnitude)
    dead_band_N: float = 4.0  # a stopped thruster starts only above this |command| (4% of max)
    stop_band_ratio: float = 0.5  # a running thruster stops below ratio * dead_band_N
    time_constant_s: float = 0.15  # first-order lag of the produced thrust (assumed)

    def __post_init__(self) -> None:
        """Check that the geometry is consistent and the limits make sense."""
        n = len(self.positions_body_m)
        if len(self.directions_body) != n or len(self.names) != n or n == 0:
            raise ConfigError(
                f"need as many directions and names as positions ({n}), got "
                f"{len(self.directions_body)} and {len(self.names)}"
            )
        for d in self.directions_body:
            if abs(math.hypot(*d) - 1.0) > 1e-6:
                raise ConfigError(f"thruster directions must be unit vectors, got {d}")
        if self.max_thrust_N <= 0 or self.max_reverse_thrust_N <= 0:
            raise ConfigError("max_thrust_N and max_reverse_thrust_N must be > 0")
        if not 0 <= self.dead_band_N < min(self.max_thrust_N, self.max_reverse_thrust_N):
            raise ConfigError(f"dead_band_N must be in [0, max thrust), got {self.dead_band_N}")
        if not 0 <= self.stop_band_ratio <= 1:
            raise ConfigError(f"stop_band_ratio must be in [0, 1], got {self.stop_band_ratio}")
        if self.time_constant_s < 0:
            raise ConfigError(f"time_constant_s must be >= 0, got {self.time_constant_s}")

    @property
    def stop_band_N(self) -> float:
        """|command| below which a running thruster stops [N]."""
        return self.stop_band_ratio * self.dead_band_N

    @property
    def count(self) -> int:
        """Number of thrusters."""
        return len(self.positions_body_m)

    @property
    def f_min(self) -> np.ndarray:
        """(n,) lower thrust limits [N]."""
        return np.full(self.count, -self.max_reverse_thrust_N)

    @property
    def f_max(self) -> np.ndarray:
        """(n,) upper thrust limits [N]."""
        return np.full(self.count, self.max_thrust_N)


def configuration_matrix(params: ThrusterParams) -> np.ndarray:
    """(6, n) thruster configuration matrix B: tau_body = B @ f, rows [X Y Z K M N].

    Column i is [d_i; r_i x d_i] for a thruster at r_i pushing along d_i.
    """
    P = np.array(params.positions_body_m, dtype=float)
    D = np.array(params.directions_body, dtype=float)
    return np.vstack([D.T, np.cross(P, D).T])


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
