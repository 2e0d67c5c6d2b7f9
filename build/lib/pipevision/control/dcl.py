"""Dynamic Control Layer: PI regulators with feedforward and anti-windup (paper section III-C).

The vehicle DCL is one PI regulator per degree of freedom, independent of the others, each with
a feedforward input; the arm DCL is the joints' own PI velocity loops (see
`pipevision.sim.plant.arm_plant`, which uses the same `PIController`). Anti-windup is by
back-calculation: while the output is saturated the integrator is bled by
`kaw * (u_sat - u_raw)`, so it stops growing and recovers quickly when the error changes sign.

    e = ref - meas
    u_raw = ff + kp e + I,   u = clip(u_raw, u_min, u_max)
    I' = ki e + kaw (u - u_raw)

Vehicle feedforward: the force that holds the reference velocity in steady state, from the
controller's own (nominal) model: the damping D(nu_ref) nu_ref plus the restoring force of the
net buoyancy along the estimated gravity direction. MARIS controlled surge, sway, heave and yaw;
roll and pitch are passive (non-actuated, paper section III-B8) and get zero output.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Any

import numpy as np

from pipevision.control.allocation import DEFAULT_LEVELS, PriorityAllocator
from pipevision.errors import ConfigError
from pipevision.vehicle_params import ThrusterParams, VehicleParams, configuration_matrix

Vec6 = tuple[float, float, float, float, float, float]


class PIController:
    """Vectorised independent PI regulators with feedforward and back-calculation anti-windup."""

    def __init__(
        self,
        kp: Sequence[float] | np.ndarray,
        ki: Sequence[float] | np.ndarray | float,
        u_min: Sequence[float] | np.ndarray | float,
        u_max: Sequence[float] | np.ndarray | float,
        kaw: Sequence[float] | np.ndarray | None = None,
    ) -> None:
        """Create `n` regulators, n = len(kp).

        Args:
            kp: (n,) proportional gains [output unit / error unit].
            ki: (n,) or scalar integral gains [output unit / (error unit s)].
            u_min: (n,) or scalar lower output limits.
            u_max: (n,) or scalar upper output limits.
            kaw: (n,) anti-windup back-calculation gains [1/s]; default ki / kp (tracking time
                constant equal to the integral time), or 0 where kp is 0.
        """
        self.kp = np.asarray(kp, dtype=float).reshape(-1)
        n = self.kp.size
        self.ki = np.broadcast_to(np.asarray(ki, dtype=float), (n,)).copy()
        self.u_min = np.broadcast_to(np.asarray(u_min, dtype=float), (n,)).copy()
        self.u_max = np.broadcast_to(np.asarray(u_max, dtype=float), (n,)).copy()
        if np.any(self.u_min > self.u_max):
            raise ConfigError(f"need u_min <= u_max, got {self.u_min} and {self.u_max}")
        if np.any(self.kp < 0) or np.any(self.ki < 0):
            raise ConfigError(f"gains must be >= 0, got kp={self.kp}, ki={self.ki}")
        if kaw is None:
            safe_kp = np.where(self.kp > 0, self.kp, 1.0)
            kaw_arr = np.where(self.kp > 0, self.ki / safe_kp, 0.0)
        else:
            kaw_arr = np.broadcast_to(np.asarray(kaw, dtype=float), (n,)).copy()
        self.kaw = kaw_arr
        self.integral = np.zeros(n)  # integrator state, in output units
        self._u = self._u_raw = np.zeros(n)
        self._dt, self._ki_dt, self._kaw_dt = -1.0, self.ki, self.kaw

    def update(
        self, ref: np.ndarray, meas: np.ndarray, dt: float, ff: np.ndarray | float = 0.0
    ) -> np.ndarray:
        """One regulator step of length `dt` [s]; return the (n,) saturated output."""
        if dt != self._dt:
            self._dt, self._ki_dt, self._kaw_dt = dt, dt * self.ki, dt * self.kaw
        e = ref - meas
        u_raw = ff + self.kp * e + self.integral
        u = np.minimum(np.maximum(u_raw, self.u_min), self.u_max)
        self.integral = self.integral + self._ki_dt * e + self._kaw_dt * (u - u_raw)
        self._u, self._u_raw = u, u_raw
        return u

    @property
    def saturated(self) -> np.ndarray:
        """(n,) bool: which outputs hit a limit at the last update."""
        return self._u != self._u_raw

    def reset(self) -> None:
        """Empty the integrators."""
        self.integral = np.zeros_like(self.integral)


TAU_MAX_STEP = 10.0  # tau_max: the allocator's reach rounded down to this [N, N m] (a margin)


def thrust_limits(
    thrusters: ThrusterParams, levels: Sequence[Sequence[int]] = DEFAULT_LEVELS
) -> Vec6:
    """(6,) |tau| limits [N, N m] per DOF: what the allocation gives on each DOF alone.

    Rounded down to TAU_MAX_STEP; 0 on the DOFs no allocation level lists (roll and pitch).
    """
    return _thrust_limits(thrusters, tuple(tuple(int(i) for i in lev) for lev in levels))


@lru_cache(maxsize=8)
def _thrust_limits(thrusters: ThrusterParams, levels: tuple[tuple[int, ...], ...]) -> Vec6:
    allocator = PriorityAllocator(
        configuration_matrix(thrusters), thrusters.f_min, thrusters.f_max, levels
    )
    t = np.floor(allocator.max_wrench() / TAU_MAX_STEP + 1e-9) * TAU_MAX_STEP
    return (float(t[0]), float(t[1]), float(t[2]), float(t[3]), float(t[4]), float(t[5]))


def vehicle_fields(
    vehicle: VehicleParams,
    tau_max: Vec6,
    bandwidth_rad_s: float = 1.0,
    yaw_bandwidth_rad_s: float = 1.5,
) -> dict[str, Any]:
    """The `VehicleDCLConfig` fields derived from a vehicle and its output limits.

    kp = M_ii * bandwidth, ki = kp * bandwidth / 2 on the DOFs with tau_max > 0; the
    feedforward uses the vehicle's own damping and net weight.
    """
    M = np.asarray(vehicle.mass_diag, dtype=float)
    bw = np.array([bandwidth_rad_s] * 5 + [yaw_bandwidth_rad_s])
    kp = np.where(np.array(tau_max) > 0, M * bw, 0.0)
    ki = kp * bw / 2.0
    return {
        "kp": tuple(kp.tolist()),
        "ki": tuple(ki.tolist()),
        "tau_max": tau_max,
        "ff_linear_damping": tuple(vehicle.linear_damping),
        "ff_quadratic_damping": tuple(vehicle.quadratic_damping),
        "ff_net_weight_N": float(vehicle.net_weight_N),
    }


def _default_fields() -> dict[str, Any]:
    """`vehicle_fields` of the default vehicle with the default thrusters' limits."""
    return vehicle_fields(VehicleParams(), thrust_limits(ThrusterParams()))


def _of_default_vehicle(name: str) -> Any:
    """A dataclass field defaulting to `name` of `_default_fields()`."""
    return field(default_factory=lambda: _default_fields()[name])


@dataclass(frozen=True)
class VehicleDCLConfig:
    """Gains, limits and nominal model of the vehicle velocity regulators, per DOF [u v w p q r].

    Defaults are `for_vehicle(VehicleParams())`: kp = M_ii * 1 rad/s (yaw 1.5 rad/s), PI zero
    at half that, tau_max from the default thrusters through the allocation; tuned in
    simulation, not on the R2.
    """

    kp: Vec6 = _of_default_vehicle("kp")  # [N/(m/s)] x3, [N m/(rad/s)] x3
    ki: Vec6 = _of_default_vehicle("ki")  # [N/m] x3, [N m/rad] x3
    tau_max: Vec6 = _of_default_vehicle("tau_max")  # output limits |tau| (allocation)
    use_feedforward: bool = True  # add the nominal-model feedforward
    ff_linear_damping: Vec6 = _of_default_vehicle("ff_linear_damping")  # controller's model
    ff_quadratic_damping: Vec6 = _of_default_vehicle("ff_quadratic_damping")
    # W - B of the controller's model (< 0: floats up)
    ff_net_weight_N: float = _of_default_vehicle("ff_net_weight_N")

    def __post_init__(self) -> None:
        """Check lengths."""
        for name in ("kp", "ki", "tau_max", "ff_linear_damping", "ff_quadratic_damping"):
            if len(getattr(self, name)) != 6:
                raise ConfigError(f"{name} needs 6 values [u v w p q r], got {getattr(self, name)}")

    @classmethod
    def for_vehicle(
        cls,
        params: VehicleParams,
        bandwidth_rad_s: float = 1.0,
        yaw_bandwidth_rad_s: float = 1.5,
        tau_max: Vec6 | None = None,
        thrusters: ThrusterParams | None = None,
        **kwargs: Any,
    ) -> VehicleDCLConfig:
        """Gains and nominal model from vehicle parameters (see `vehicle_fields`).

        `tau_max` default: `thrust_limits(thrusters)` (default `ThrusterParams()`).
        """
        if tau_max is None:
            tau_max = thrust_limits(thrusters if thrusters is not None else ThrusterParams())
        fields = vehicle_fields(params, tau_max, bandwidth_rad_s, yaw_bandwidth_rad_s)
        return cls(**fields, **kwargs)

    @property
    def actuated(self) -> np.ndarray:
        """(6,) bool: DOFs with a non-zero output limit."""
        return np.array(self.tau_max) > 0


class VehicleDCL:
    """Six independent PI + feedforward velocity regulators producing tau_body (6,)."""

    def __init__(self, config: VehicleDCLConfig | None = None) -> None:
        """Create the regulators with empty integrators."""
        self.config = config if config is not None else VehicleDCLConfig()
        c = self.config
        tmax = np.array(c.tau_max)
        self.pi = PIController(c.kp, c.ki, -tmax, tmax)
        self._mask = c.actuated.astype(float)
        self._dl = np.array(c.ff_linear_damping)
        self._dq = np.array(c.ff_quadratic_damping)

    def feedforward(self, nu_ref: np.ndarray, gravity_body: np.ndarray | None = None) -> np.ndarray:
        """(6,) feedforward [N, N m]: D(nu_ref) nu_ref - (W - B) gravity_body on actuated DOFs.

        Args:
            nu_ref: (6,) reference body velocity.
            gravity_body: (3,) unit gravity direction in body (row 2 of R_ned_body); default
                level, (0, 0, 1).
        """
        ff = (self._dl + self._dq * np.abs(nu_ref)) * nu_ref
        k = (0.0, 0.0, 1.0) if gravity_body is None else gravity_body
        w = self.config.ff_net_weight_N
        ff[0] -= w * k[0]
        ff[1] -= w * k[1]
        ff[2] -= w * k[2]
        return ff * self._mask

    def update(
        self,
        nu_ref: np.ndarray,
        nu_meas: np.ndarray,
        dt: float,
        gravity_body: np.ndarray | None = None,
    ) -> np.ndarray:
        """One step of length `dt` [s]: (6,) tau_body request [N, N m], zero on passive DOFs."""
        ff = self.feedforward(nu_ref, gravity_body) if self.config.use_feedforward else 0.0
        return self.pi.update(nu_ref, nu_meas, dt, ff) * self._mask

    def reset(self) -> None:
        """Empty the integrators."""
        self.pi.reset()
