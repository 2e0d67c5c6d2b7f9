import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from pipevision.errors import ConfigError
from pipevision.sim.plant.clock import euler_step, get_integrator, heun_step, rk4_step
from pipevision.sim.plant.vehicle import VehicleModel, quat_wxyz_from_rpy, rpy_from_quat_wxyz
from pipevision.transforms import R_from_quat_wxyz
from pipevision.vehicle_params import VehicleParams

ZERO6 = [0.0] * 6


def _random_state(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    rpy = rng.uniform([-0.4, -0.4, -math.pi], [0.4, 0.4, math.pi])
    nu = rng.uniform(-1, 1, 6) * np.array([0.6, 0.4, 0.3, 0.5, 0.5, 0.6])
    return rpy, nu


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_free_decay_energy_never_increases(seed):
    """No thrust, no current: dE/dt = -nu^T D nu <= 0 (Coriolis is skew, restoring conservative)."""
    rng = np.random.default_rng(seed)
    rpy, nu = _random_state(rng)
    v = VehicleModel()
    v.reset((0.0, 0.0, 2.0), rpy, nu)
    energies = [v.energy()]
    for _ in range(2000):  # 20 s
        v.step(ZERO6, 0.01)
        energies.append(v.energy())
    dE = np.diff(energies)
    assert dE.max() <= 1e-9
    assert energies[-1] < energies[0] - 10.0  # a lot was dissipated
    # roll and pitch settle back to level (CB above CG), rotation rates die out
    assert np.abs(v.rpy[:2]).max() < 0.02
    assert np.abs(v.nu[3:]).max() < 0.1 * np.abs(nu[3:]).max()


def test_energy_is_conserved_without_damping():
    """With D = 0, RK4 keeps T + U constant: the Coriolis terms do no work."""
    p = VehicleParams(linear_damping=(0.0,) * 6, quadratic_damping=(0.0,) * 6)
    v = VehicleModel(p)
    v.reset((0.0, 0.0, 2.0), (0.2, -0.1, 0.5), (0.3, -0.2, 0.1, 0.3, -0.2, 0.4))
    e0 = v.energy()
    for _ in range(1000):
        v.step(ZERO6, 0.01)
    assert abs(v.energy() - e0) < 1e-6 * abs(e0) + 1e-6


@pytest.mark.parametrize(
    ("dof", "force"), [(0, 100.0), (1, -80.0), (2, 150.0), (5, 20.0), (0, 5.0)]
)
def test_steady_state_velocity_matches_damping(dof, force):
    """Constant force F on one DOF: (d_l + d_q |u|) u = F at steady state."""
    p = VehicleParams(buoyancy_ratio=1.0)
    v = VehicleModel(p)
    v.reset((0.0, 0.0, 2.0))
    tau = [0.0] * 6
    tau[dof] = force
    for _ in range(8000):  # 80 s, many time constants M / d
        v.step(tau, 0.01)
    dl, dq = p.linear_damping[dof], p.quadratic_damping[dof]
    expected = math.copysign((-dl + math.sqrt(dl * dl + 4 * dq * abs(force))) / (2 * dq), force)
    assert v.nu[dof] == pytest.approx(expected, rel=1e-4)
    others = np.delete(v.nu, dof)
    assert np.abs(others).max() < 1e-6


def test_net_buoyancy_gives_terminal_rise_velocity():
    p = VehicleParams()  # 0.5% positively buoyant
    v = VehicleModel(p)
    v.reset((0.0, 0.0, 3.0))
    for _ in range(6000):
        v.step(ZERO6, 0.01)
    lift = p.buoyancy_N - p.weight_N
    dl, dq = p.linear_damping[2], p.quadratic_damping[2]
    w_expected = -(-dl + math.sqrt(dl * dl + 4 * dq * lift)) / (2 * dq)
    assert v.nu[2] == pytest.approx(w_expected, rel=1e-4)
    assert v.p_ned[2] < 3.0  # it rose (NED: z down)


def test_roll_oscillation_period_matches_metacentric_height():
    """Small roll: (Ix + K_p) phi'' + d phi' + B BG phi = 0."""
    p = VehicleParams(buoyancy_ratio=1.0, quadratic_damping=(0.0,) * 6)
    v = VehicleModel(p)
    v.reset((0.0, 0.0, 2.0), (0.02, 0.0, 0.0))
    dt, rolls = 0.005, []
    for _ in range(4000):
        v.step(ZERO6, dt)
        rolls.append(v.rpy[0])
    r = np.array(rolls)
    ups = np.flatnonzero((r[:-1] < 0) & (r[1:] >= 0))
    period = np.diff(ups).mean() * dt
    inertia = p.inertia_kg_m2[0] + p.added_mass[3]
    k = p.buoyancy_N * -p.r_cb_body_m[2]
    wn = math.sqrt(k / inertia)
    zeta = p.linear_damping[3] / (2 * math.sqrt(k * inertia))
    assert period == pytest.approx(2 * math.pi / (wn * math.sqrt(1 - zeta**2)), rel=0.01)


def test_vehicle_drifts_with_the_current():
    """No thrust in a current: the velocity relative to water decays, over ground -> current."""
    current = np.array([0.2, -0.1, 0.0])
    v = VehicleModel(VehicleParams(buoyancy_ratio=1.0, current_ned_m_s=tuple(current)))
    v.reset((0.0, 0.0, 2.0), (0.0, 0.0, 0.7))
    for _ in range(4000):  # 200 s (RK4 at 20 Hz resolves the 2 rad/s roll mode well)
        v.step(ZERO6, 0.05)
    v_ned = v.R_ned_body @ v.nu[:3]
    np.testing.assert_allclose(v_ned, current, atol=2e-3)


def test_kinematics_of_the_derivative():
    """p' = R v and quat' = 1/2 q (x) (0, omega), checked against scipy rotations."""
    rng = np.random.default_rng(3)
    v = VehicleModel()
    for _ in range(10):
        rpy, nu = _random_state(rng)
        v.reset(rng.normal(size=3), rpy, nu)
        x = v.x
        xdot = v.derivative(x, ZERO6)
        np.testing.assert_allclose(xdot[0:3], v.R_ned_body @ nu[:3], atol=1e-12)
        h = 1e-6
        w, qx, qy, qz = x[3:7]
        r0 = Rotation.from_quat([qx, qy, qz, w])
        r1 = r0 * Rotation.from_rotvec(nu[3:] * h)
        q1 = r1.as_quat()
        q1_wxyz = np.array([q1[3], q1[0], q1[1], q1[2]])
        q1_wxyz *= np.sign(q1_wxyz @ np.array(x[3:7]))
        np.testing.assert_allclose((q1_wxyz - x[3:7]) / h, xdot[3:7], atol=1e-5)


def test_coriolis_and_munk_terms_have_the_physical_signs():
    """Turning while surging swings the velocity to port; sway added mass > surge destabilises."""
    p = VehicleParams(buoyancy_ratio=1.0)
    v = VehicleModel(p)
    m = p.mass_kg
    a = p.added_mass
    u, r = 0.5, 0.2
    v.reset((0.0, 0.0, 2.0), (0.0, 0.0, 0.0), (u, 0.0, 0.0, 0.0, 0.0, r))
    xdot = v.derivative(v.x, ZERO6)
    # v' = -(m + X_u') u r / (m + Y_v'): a straight path seen from a body turning to starboard
    assert xdot[8] == pytest.approx(-(m + a[0]) * u * r / (m + a[1]), rel=1e-12)
    vs = 0.2
    v.reset((0.0, 0.0, 2.0), (0.0, 0.0, 0.0), (u, vs, 0.0, 0.0, 0.0, 0.0))
    xdot = v.derivative(v.x, ZERO6)
    # Munk moment N = (X_u' - Y_v') u v turns the nose away from the velocity (r' < 0 here)
    expected = (a[0] - a[1]) * u * vs / (p.inertia_kg_m2[2] + a[5])
    assert xdot[12] == pytest.approx(expected, rel=1e-12) and expected < 0


def test_rotation_helpers_agree_with_scipy():
    rng = np.random.default_rng(4)
    for _ in range(20):
        rpy = rng.uniform([-1.5, -1.5, -3.1], [1.5, 1.5, 3.1])
        q = quat_wxyz_from_rpy(rpy)
        R_ref = Rotation.from_euler("ZYX", rpy[::-1]).as_matrix()
        np.testing.assert_allclose(np.reshape(R_from_quat_wxyz(q), (3, 3)), R_ref, atol=1e-12)
        np.testing.assert_allclose(rpy_from_quat_wxyz(q), rpy, atol=1e-9)


def test_state_snapshot_uses_scipy_quaternion_order():
    v = VehicleModel()
    v.reset((1.0, 2.0, 3.0), (0.1, 0.2, 0.3))
    s = v.state()
    R = Rotation.from_quat(s.quat_xyzw).as_matrix()
    np.testing.assert_allclose(R, v.R_ned_body, atol=1e-12)
    np.testing.assert_allclose(s.rpy, [0.1, 0.2, 0.3], atol=1e-12)
    np.testing.assert_allclose(s.p_ned, [1.0, 2.0, 3.0])


def test_restoring_is_the_gradient_of_the_potential():
    """g(eta) about the body axes equals dU/dtheta for small body rotations."""
    v = VehicleModel(VehicleParams(r_cb_body_m=(0.02, -0.01, -0.08)))
    v.reset((0.0, 0.0, 2.0), (0.3, -0.2, 1.0))
    g = v.restoring_body()
    x0, h = v.x, 1e-6
    for axis in range(3):
        rot = np.zeros(3)
        rot[axis] = h
        w, qx, qy, qz = x0[3:7]
        r = Rotation.from_quat([qx, qy, qz, w]) * Rotation.from_rotvec(rot)
        qn = r.as_quat()
        v.set_x(x0[:3] + [qn[3], qn[0], qn[1], qn[2]] + x0[7:])
        u_plus = v.potential_energy()
        v.set_x(x0)
        assert (u_plus - v.potential_energy()) / h == pytest.approx(g[3 + axis], abs=1e-3)


@pytest.mark.parametrize(("step", "order"), [(euler_step, 1), (heun_step, 2), (rk4_step, 4)])
def test_integrators_converge_at_their_order(step, order):
    """Halving the step divides the error by 2^order on x' = A x (damped oscillator)."""
    A = np.array([[0.0, 1.0], [-4.0, -0.4]])
    x0 = np.array([1.0, 0.0])
    w, V = np.linalg.eig(A)
    exact = (V @ np.diag(np.exp(w * 1.0)) @ np.linalg.solve(V, x0)).real

    def f(x):
        return (A @ np.array(x)).tolist()

    errors = []
    for n in (50, 100):
        x = x0.tolist()
        for _ in range(n):
            x = step(f, x, 1.0 / n)
        errors.append(np.abs(np.array(x) - exact).max())
    assert errors[0] / errors[1] == pytest.approx(2.0**order, rel=0.15)


def test_bad_parameters_are_rejected():
    with pytest.raises(ConfigError, match="added_mass must be 6 values"):
        VehicleParams(added_mass=(1.0, 2.0))
    with pytest.raises(ConfigError, match="mass and inertia must be > 0"):
        VehicleParams(mass_kg=-1.0)
    with pytest.raises(ConfigError, match="unknown integrator 'rk5'"):
        get_integrator("rk5")
    with pytest.raises(ConfigError, match="reset needs p_ned"):
        VehicleModel().reset((0.0, 0.0), (0.0, 0.0, 0.0))
    with pytest.raises(ConfigError, match="need 13 states"):
        VehicleModel().set_x([0.0] * 13)
