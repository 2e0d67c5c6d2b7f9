"""Six-DOF vehicle model in Fossen's form, integrated with a fixed step.

    M_RB nu' + C_RB(nu) nu + M_A nu_r' + C_A(nu_r) nu_r + D(nu_r) nu_r + g(eta) = tau
    p_ned' = R_ned_body v,    quat' = 1/2 quat (x) (0, omega)

Frames: world NED (z down, gravity +z); body SNAME (x forward, y starboard, z down), origin at
the centre of gravity, so M_RB = diag(m, m, m, Ix, Iy, Iz). `nu = [u v w p q r]` is the body
velocity over ground [m/s, rad/s]; `nu_r = nu - nu_c` is the velocity relative to the water, with
a constant, irrotational sea current `v_c` given in NED (`nu_c = [R^T v_c; 0]`, so
`nu_c' = [-omega x v_c^b; 0]`). Both Coriolis matrices use the skew-symmetric Kirchhoff form
C(nu) nu = [omega x h1; v x h1 + omega x h2] with h = M nu, so with no thrust, no current and
positive damping the energy 1/2 nu^T M nu + U(eta) can only decrease.

The right-hand side is written with Python floats: for 13 states this is several times faster
than numpy (see docs/plant.md for the timings).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from pipevision.errors import ConfigError
from pipevision.sim.plant.clock import get_integrator
from pipevision.transforms import R_from_quat_wxyz, quat_wxyz_from_rpy, rpy_from_quat_wxyz
from pipevision.vehicle_params import VehicleParams


@dataclass(frozen=True, eq=False)
class VehicleState:
    """Vehicle pose in world NED and velocity in body frame at one instant."""

    t_s: float  # simulated time [s]
    p_ned: np.ndarray  # (3,) position of the CG in NED [m]
    quat_xyzw: np.ndarray  # (4,) attitude of body in NED, scipy order (w last)
    nu: np.ndarray  # (6,) [u v w p q r] body velocity over ground [m/s, rad/s]

    @property
    def R_ned_body(self) -> np.ndarray:
        """(3, 3) rotation mapping body vectors into NED."""
        x, y, z, w = self.quat_xyzw
        return np.array(R_from_quat_wxyz((w, x, y, z))).reshape(3, 3)

    @property
    def rpy(self) -> np.ndarray:
        """(3,) roll, pitch, yaw (ZYX Euler) [rad]."""
        x, y, z, w = self.quat_xyzw
        return np.array(rpy_from_quat_wxyz((w, x, y, z)))


class VehicleModel:
    """Fossen 6-DOF vehicle, stepped with a fixed-step integrator on 13 states.

    The raw state is the list `[x y z  qw qx qy qz  u v w p q r]` (NED position [m], attitude
    quaternion in w-first order, body velocity). Public accessors return numpy arrays and the
    scipy (w-last) quaternion order.
    """

    def __init__(self, params: VehicleParams | None = None, integrator: str = "rk4") -> None:
        """Create the model at rest at the NED origin, level, heading north."""
        self.params = params if params is not None else VehicleParams()
        self._integrate = get_integrator(integrator)
        self._current = list(self.params.current_ned_m_s)
        self._tau = [0.0] * 6
        self._x = [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0] + [0.0] * 6
        self.t_s = 0.0
        self._f = self._make_rhs()

    # ----------------------------------------------------------------- state in and out
    def reset(
        self,
        p_ned: Sequence[float] | np.ndarray = (0.0, 0.0, 0.0),
        rpy: Sequence[float] | np.ndarray = (0.0, 0.0, 0.0),
        nu: Sequence[float] | np.ndarray | None = None,
        t_s: float = 0.0,
    ) -> None:
        """Place the vehicle at `p_ned` [m] with attitude `rpy` [rad] and velocity `nu` (6,)."""
        nu_list = [0.0] * 6 if nu is None else [float(v) for v in nu]
        if len(p_ned) != 3 or len(rpy) != 3 or len(nu_list) != 6:
            raise ConfigError(
                f"reset needs p_ned (3,), rpy (3,), nu (6,); got lengths "
                f"{len(p_ned)}, {len(rpy)}, {len(nu_list)}"
            )
        self._x = [float(v) for v in p_ned] + quat_wxyz_from_rpy(rpy) + nu_list
        self.t_s = float(t_s)

    def set_current(self, current_ned_m_s: Sequence[float]) -> None:
        """Change the (constant, irrotational) sea current, given in NED [m/s]."""
        self._current[:] = [float(v) for v in current_ned_m_s]

    @property
    def x(self) -> list[float]:
        """Copy of the raw 13-state list (position, quaternion w-first, nu)."""
        return list(self._x)

    @property
    def x_view(self) -> list[float]:
        """The raw 13-state list itself, without a copy (for fast reads; do not modify)."""
        return self._x

    def set_x(self, x: Sequence[float]) -> None:
        """Set the raw 13-state list; the quaternion is normalised."""
        xs = [float(v) for v in x]
        n = math.sqrt(sum(v * v for v in xs[3:7])) if len(xs) == 13 else 0.0
        if n == 0.0:
            raise ConfigError(f"need 13 states with a non-zero quaternion, got {len(xs)} values")
        xs[3:7] = [v / n for v in xs[3:7]]
        self._x = xs

    @property
    def p_ned(self) -> np.ndarray:
        """(3,) position [m] in NED."""
        return np.array(self._x[0:3])

    @property
    def nu(self) -> np.ndarray:
        """(6,) body velocity [u v w p q r] [m/s, rad/s]."""
        return np.array(self._x[7:13])

    @property
    def R_ned_body(self) -> np.ndarray:
        """(3, 3) rotation mapping body vectors into NED."""
        return np.array(R_from_quat_wxyz(self._x[3:7])).reshape(3, 3)

    @property
    def rpy(self) -> np.ndarray:
        """(3,) roll, pitch, yaw [rad]."""
        return np.array(rpy_from_quat_wxyz(self._x[3:7]))

    def state(self) -> VehicleState:
        """Frozen snapshot of the current state."""
        w, x, y, z = self._x[3:7]
        return VehicleState(self.t_s, self.p_ned, np.array([x, y, z, w]), self.nu)

    # ----------------------------------------------------------------- dynamics
    def step(self, tau_body: Sequence[float], dt: float) -> None:
        """Advance by `dt` [s] holding the generalised force `tau_body` (6,) [N, N m] constant."""
        self._tau[:] = tau_body.tolist() if isinstance(tau_body, np.ndarray) else tau_body
        x = self._integrate(self._f, self._x, dt)
        n = 1.0 / math.sqrt(x[3] * x[3] + x[4] * x[4] + x[5] * x[5] + x[6] * x[6])
        x[3] *= n
        x[4] *= n
        x[5] *= n
        x[6] *= n
        self._x = x
        self.t_s += dt

    def derivative(self, x: Sequence[float], tau_body: Sequence[float]) -> list[float]:
        """Time derivative of the 13-state list `x` under generalised force `tau_body` (6,)."""
        self._tau[:] = [float(v) for v in tau_body]
        return self._f(list(x))

    def _make_rhs(self) -> Callable[[list[float]], list[float]]:
        """Build the right-hand side as a closure over local floats (fast attribute access)."""
        prm = self.params
        m = prm.mass_kg
        ix, iy, iz = prm.inertia_kg_m2
        a0, a1, a2, a3, a4, a5 = prm.added_mass
        l0, l1, l2, l3, l4, l5 = prm.linear_damping
        q0, q1, q2, q3, q4, q5 = prm.quadratic_damping
        mi0, mi1, mi2, mi3, mi4, mi5 = (1.0 / v for v in prm.mass_diag.tolist())
        wmb = prm.weight_N - prm.buoyancy_N
        bxb, byb, bzb = (prm.buoyancy_N * v for v in prm.r_cb_body_m)
        tau, cur = self._tau, self._current
        fabs = abs

        def rhs(x: list[float]) -> list[float]:
            _, _, _, qw, qx, qy, qz, u, v, w, p, q, r = x
            xx, yy, zz = qx * qx, qy * qy, qz * qz
            xy, xz, yz, wx, wy, wz = qx * qy, qx * qz, qy * qz, qw * qx, qw * qy, qw * qz
            r00, r01, r02 = 1.0 - 2.0 * (yy + zz), 2.0 * (xy - wz), 2.0 * (xz + wy)
            r10, r11, r12 = 2.0 * (xy + wz), 1.0 - 2.0 * (xx + zz), 2.0 * (yz - wx)
            r20, r21, r22 = 2.0 * (xz - wy), 2.0 * (yz + wx), 1.0 - 2.0 * (xx + yy)
            cx, cy, cz = cur
            uc = r00 * cx + r10 * cy + r20 * cz  # current in body = R^T v_c
            vc = r01 * cx + r11 * cy + r21 * cz
            wc = r02 * cx + r12 * cy + r22 * cz
            ur, vr, wr = u - uc, v - vc, w - wc
            # C_RB nu = [m omega x v; omega x I omega]
            hp, hq, hr = ix * p, iy * q, iz * r
            c0, c1, c2 = m * (q * w - r * v), m * (r * u - p * w), m * (p * v - q * u)
            c3, c4, c5 = q * hr - r * hq, r * hp - p * hr, p * hq - q * hp
            # C_A nu_r = [omega x h1; v_r x h1 + omega x h2], h = M_A nu_r
            h0, h1, h2, h3, h4, h5 = a0 * ur, a1 * vr, a2 * wr, a3 * p, a4 * q, a5 * r
            c0 += q * h2 - r * h1
            c1 += r * h0 - p * h2
            c2 += p * h1 - q * h0
            c3 += vr * h2 - wr * h1 + q * h5 - r * h4
            c4 += wr * h0 - ur * h2 + r * h3 - p * h5
            c5 += ur * h1 - vr * h0 + p * h4 - q * h3
            # restoring g(eta) = -[(W - B) k; -B r_b x k], k = R^T e_z (gravity in body)
            g3 = byb * r22 - bzb * r21
            g4 = bzb * r20 - bxb * r22
            g5 = bxb * r21 - byb * r20
            # M_A nu_c' with nu_c' = -omega x v_c^b
            e0, e1, e2 = a0 * (r * vc - q * wc), a1 * (p * wc - r * uc), a2 * (q * uc - p * vc)
            return [
                r00 * u + r01 * v + r02 * w,
                r10 * u + r11 * v + r12 * w,
                r20 * u + r21 * v + r22 * w,
                0.5 * (-qx * p - qy * q - qz * r),
                0.5 * (qw * p + qy * r - qz * q),
                0.5 * (qw * q + qz * p - qx * r),
                0.5 * (qw * r + qx * q - qy * p),
                (tau[0] + e0 - c0 - (l0 + q0 * fabs(ur)) * ur + wmb * r20) * mi0,
                (tau[1] + e1 - c1 - (l1 + q1 * fabs(vr)) * vr + wmb * r21) * mi1,
                (tau[2] + e2 - c2 - (l2 + q2 * fabs(wr)) * wr + wmb * r22) * mi2,
                (tau[3] - c3 - (l3 + q3 * fabs(p)) * p - g3) * mi3,
                (tau[4] - c4 - (l4 + q4 * fabs(q)) * q - g4) * mi4,
                (tau[5] - c5 - (l5 + q5 * fabs(r)) * r - g5) * mi5,
            ]

        return rhs

    # ----------------------------------------------------------------- model terms
    def restoring_body(self, R_ned_body: np.ndarray | None = None) -> np.ndarray:
        """(6,) restoring generalised force g(eta) [N, N m] (it enters as -g on the right side)."""
        R = self.R_ned_body if R_ned_body is None else np.asarray(R_ned_body, dtype=float)
        k = R[2]  # gravity direction in body = R^T e_z
        prm = self.params
        f = -(prm.weight_N - prm.buoyancy_N) * k
        mom = prm.buoyancy_N * np.cross(np.array(prm.r_cb_body_m), k)
        return np.concatenate([f, mom])

    def potential_energy(self) -> float:
        """U(eta) = -(W - B) z + B (R r_b)_z [J], zero at the origin when level."""
        prm = self.params
        R = self.R_ned_body
        return float(
            -(prm.weight_N - prm.buoyancy_N) * self._x[2]
            + prm.buoyancy_N * (R[2] @ np.array(prm.r_cb_body_m))
        )

    def kinetic_energy(self) -> float:
        """T = 1/2 nu^T (M_RB + M_A) nu [J] (velocity over ground; exact only with no current)."""
        nu = self.nu
        return float(0.5 * nu @ (self.params.mass_diag * nu))

    def energy(self) -> float:
        """Total mechanical energy T + U [J]; non-increasing with no thrust and no current."""
        return self.kinetic_energy() + self.potential_energy()
