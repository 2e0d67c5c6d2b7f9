"""The vehicle's model: its rigid-body, hydrodynamic and thruster parameters (one home).

`VehicleParams` (mass, inertia, added mass, damping, buoyancy, current) and `ThrusterParams`
(the eight thrusters' geometry and limits) with the configuration matrix `B` (tau = B f). The
simulated plant (`pipevision.sim.plant.vehicle`, `pipevision.sim.plant.thrusters`) integrates
them, and the controller's DCL and thrust allocation (`pipevision.control`) derive their
defaults from them; both import this core module, neither the other.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from pipevision.errors import ConfigError

Vec3 = tuple[float, float, float]
Vec6 = tuple[float, float, float, float, float, float]


@dataclass(frozen=True)
class VehicleParams:
    """Rigid-body, hydrodynamic and hydrostatic parameters (DESIGN.md section 4 defaults).

    A 400 kg R2-class ROV scaled from the public RexROV model; diagonal added mass and damping.
    """

    mass_kg: float = 400.0  # dry mass (R2: 350-500 kg)
    inertia_kg_m2: Vec3 = (40.0, 61.0, 53.0)  # Ix, Iy, Iz about the centre of gravity
    added_mass: Vec6 = (167.0, 262.0, 786.0, 41.0, 65.0, 17.0)  # [kg] x3, [kg m^2] x3
    linear_damping: Vec6 = (27.0, 25.0, 261.0, 35.0, 40.0, 14.0)  # [N s/m] x3, [N m s/rad] x3
    quadratic_damping: Vec6 = (268.0, 356.0, 653.0, 52.0, 60.0, 40.0)  # [N s^2/m^2], [N m s^2]
    r_cb_body_m: Vec3 = (0.0, 0.0, -0.08)  # centre of buoyancy from CG (0.08 m above: assumed)
    buoyancy_ratio: float = 1.005  # B / W: trimmed 0.5% positive, about 20 N (assumed)
    gravity_m_s2: float = 9.81
    current_ned_m_s: Vec3 = (0.0, 0.0, 0.0)  # constant sea current (a pool has none)

    def __post_init__(self) -> None:
        """Check signs and lengths once, at construction."""
        if self.mass_kg <= 0 or min(self.inertia_kg_m2) <= 0:
            raise ConfigError(
                f"mass and inertia must be > 0, got {self.mass_kg}, {self.inertia_kg_m2}"
            )
        for name in ("added_mass", "linear_damping", "quadratic_damping"):
            val = getattr(self, name)
            if len(val) != 6 or min(val) < 0:
                raise ConfigError(f"{name} must be 6 values >= 0, got {val}")
        if self.buoyancy_ratio <= 0:
            raise ConfigError(f"buoyancy_ratio must be > 0, got {self.buoyancy_ratio}")

    @property
    def weight_N(self) -> float:
        """W = m g [N]."""
        return self.mass_kg * self.gravity_m_s2

    @property
    def buoyancy_N(self) -> float:
        """B = buoyancy_ratio * W [N]."""
        return self.buoyancy_ratio * self.weight_N

    @property
    def net_weight_N(self) -> float:
        """W - B [N]: < 0 when the vehicle floats up."""
        return self.weight_N - self.buoyancy_N

    @property
    def mass_diag(self) -> np.ndarray:
        """(6,) diagonal of M = M_RB + M_A [kg, kg m^2]."""
        m = self.mass_kg
        return np.array([m, m, m, *self.inertia_kg_m2]) + np.array(self.added_mass)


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
