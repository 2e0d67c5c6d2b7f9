import math

import numpy as np
import pytest

from pipevision.control.dcl import PIController, VehicleDCL, VehicleDCLConfig
from pipevision.errors import ConfigError
from pipevision.sim.plant.vehicle import VehicleModel
from pipevision.vehicle_params import VehicleParams


def test_pi_is_proportional_plus_integral_plus_feedforward():
    pi = PIController([2.0, 0.0], [0.5, 3.0], -100.0, 100.0)
    e = np.array([1.0, -2.0])
    u = None
    for _ in range(10):
        u = pi.update(e, np.zeros(2), 0.1, ff=np.array([5.0, 1.0]))
    # ten steps: the integrator holds 9 steps of ki e dt when the 10th output is formed
    np.testing.assert_allclose(u, [5.0 + 2.0 + 0.5 * 0.9, 1.0 - 3.0 * 2.0 * 0.9])
    np.testing.assert_allclose(pi.integral, [0.5 * 1.0, -3.0 * 2.0])


def _saturate_then_reverse(kaw):
    """A PI saturated for 10 s, then the error flips: steps until the output leaves the limit."""
    pi = PIController([1.0], [2.0], -1.0, 1.0, kaw=kaw)
    for _ in range(1000):
        pi.update(np.array([5.0]), np.zeros(1), 0.01)
    assert pi.saturated[0]
    for k in range(1, 5000):
        u = pi.update(np.array([-0.5]), np.zeros(1), 0.01)
        if u[0] < 1.0:
            return k
    return 5000


def test_back_calculation_anti_windup_recovers_fast():
    with_aw = _saturate_then_reverse(kaw=None)
    without = _saturate_then_reverse(kaw=[0.0])
    assert with_aw < 10  # leaves saturation almost at once
    assert without > 50 * with_aw  # the wound-up integrator holds it for seconds


def test_integral_action_removes_steady_state_error():
    """PI on a first-order plant with a constant disturbance: the error goes to zero."""
    pi = PIController([3.0], [4.0], -50.0, 50.0)
    y, dt = 0.0, 0.01
    for _ in range(3000):
        u = pi.update(np.array([1.0]), np.array([y]), dt)[0]
        y += dt * (-y + u - 0.7)  # disturbance -0.7
    assert y == pytest.approx(1.0, abs=1e-4)


def test_vehicle_dcl_defaults_are_derived_from_the_vehicle():
    derived = VehicleDCLConfig.for_vehicle(VehicleParams())
    default = VehicleDCLConfig()
    np.testing.assert_allclose(derived.kp, default.kp)
    np.testing.assert_allclose(derived.ki, default.ki)
    assert derived.ff_net_weight_N == pytest.approx(default.ff_net_weight_N, abs=0.01)


def test_vehicle_dcl_leaves_roll_and_pitch_passive():
    dcl = VehicleDCL()
    tau = dcl.update(np.array([0.1, 0.1, 0.1, 0.3, 0.3, 0.1]), np.zeros(6), 0.02)
    assert tau[3] == 0.0 and tau[4] == 0.0
    assert np.all(tau[[0, 1, 2, 5]] > 0)


def test_feedforward_holds_the_reference_in_steady_state():
    """ff = D(nu_ref) nu_ref - (W - B) k: with it, the model holds nu_ref with zero error."""
    p = VehicleParams()
    dcl = VehicleDCL(VehicleDCLConfig.for_vehicle(p))
    ref = np.array([0.3, -0.1, 0.05, 0.0, 0.0, 0.1])
    ff = dcl.feedforward(ref)
    dl, dq = np.array(p.linear_damping), np.array(p.quadratic_damping)
    expected = (dl + dq * np.abs(ref)) * ref
    expected[2] += p.buoyancy_N - p.weight_N
    expected[3:5] = 0.0
    np.testing.assert_allclose(ff, expected)


def test_vehicle_dcl_tracks_a_surge_step_on_the_model():
    """DCL at 50 Hz straight on the Fossen model (no thrusters): fast, no steady error."""
    p = VehicleParams()
    v = VehicleModel(p)
    v.reset((0.0, 0.0, 2.0))
    dcl = VehicleDCL(VehicleDCLConfig.for_vehicle(p))
    ref = np.array([0.3, 0.0, 0.0, 0.0, 0.0, 0.0])
    t_90 = None
    for k in range(1500):  # 30 s
        tau = dcl.update(ref, v.nu, 0.02, v.R_ned_body[2])
        for _ in range(2):
            v.step(tau.tolist(), 0.01)
        if t_90 is None and v.nu[0] >= 0.27:
            t_90 = (k + 1) * 0.02
    assert v.nu[0] == pytest.approx(0.3, abs=1e-3)
    assert t_90 is not None and t_90 < 4.0
    assert abs(v.nu[2]) < 1e-3 and abs(v.p_ned[2] - 2.0) < 0.05  # depth held (buoyancy ff)


def test_pi_rejects_bad_limits():
    with pytest.raises(ConfigError, match="u_min <= u_max"):
        PIController([1.0], [1.0], 1.0, -1.0)
    with pytest.raises(ConfigError, match="gains must be >= 0"):
        PIController([-1.0], [1.0], -1.0, 1.0)
    with pytest.raises(ConfigError, match="kp needs 6 values"):
        VehicleDCLConfig(kp=(1.0, 2.0))  # type: ignore[arg-type]


def test_saturated_output_stays_within_limits():
    pi = PIController(np.full(3, 10.0), 5.0, [-1.0, -2.0, -3.0], [1.0, 2.0, 3.0])
    rng = np.random.default_rng(0)
    for _ in range(200):
        u = pi.update(rng.normal(size=3) * 5, np.zeros(3), 0.01)
        assert np.all(np.abs(u) <= [1.0, 2.0, 3.0])
    assert math.isfinite(float(pi.integral.sum()))
