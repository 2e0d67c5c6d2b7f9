import math

import numpy as np
import pytest

from pipevision.errors import ConfigError
from pipevision.sim.plant.thrusters import Thrusters, shape_command
from pipevision.vehicle_params import ThrusterParams, configuration_matrix

C45 = math.sqrt(0.5)


def test_configuration_matrix_columns_are_force_and_moment():
    p = ThrusterParams()
    B = configuration_matrix(p)
    assert B.shape == (6, 8)
    for i, (r, d) in enumerate(zip(p.positions_body_m, p.directions_body, strict=True)):
        np.testing.assert_allclose(B[:3, i], d)
        np.testing.assert_allclose(B[3:, i], np.cross(r, d))


def test_default_layout_separates_horizontal_and_vertical_motion():
    B = configuration_matrix(ThrusterParams())
    surge = B @ np.array([1.0, 1, 1, 1, 0, 0, 0, 0])
    np.testing.assert_allclose(surge, [4 * C45, 0, 0, 0, 0, 0], atol=1e-12)
    heave = B @ np.array([0.0, 0, 0, 0, 1, 1, 1, 1])
    np.testing.assert_allclose(heave, [0, 0, 4, 0, 0, 0], atol=1e-12)
    # horizontal thrusters give yaw authority with no surge, sway or heave
    yaw = B @ np.array([-1.0, 1, -1, 1, 0, 0, 0, 0])
    assert yaw[5] > 2.0
    np.testing.assert_allclose(yaw[:5], 0.0, atol=1e-12)


def test_shape_command_saturates_and_zeroes_the_dead_band():
    p = ThrusterParams(max_thrust_N=100.0, max_reverse_thrust_N=70.0, dead_band_N=4.0)
    f = shape_command(np.array([150.0, -90.0, 3.9, -3.9, 4.0, -5.0, 0.0, 50.0]), p)
    np.testing.assert_allclose(f, [100.0, -70.0, 0.0, 0.0, 4.0, -5.0, 0.0, 50.0])


def test_running_thrusters_stop_only_below_the_stop_band():
    p = ThrusterParams(dead_band_N=4.0, stop_band_ratio=0.5)
    cmd = np.array([3.0, 3.0, 1.5, 1.5, 0, 0, 0, 0])
    running = np.array([True, False, True, False, False, False, False, False])
    np.testing.assert_allclose(shape_command(cmd, p, running), [3.0, 0, 0, 0, 0, 0, 0, 0])


def test_thruster_hysteresis_over_a_command_ramp():
    """A ramp 0 -> 6 -> 0 N: thrust starts at the dead band going up, stops at the stop band."""
    th = Thrusters(ThrusterParams(dead_band_N=4.0, stop_band_ratio=0.5))
    ramp = np.concatenate([np.linspace(0, 6, 61), np.linspace(6, 0, 61)])
    out = []
    for c in ramp:
        th.command(np.full(8, c))
        out.append(th.target_N[0])
    out = np.array(out)
    up, down = ramp[:61], ramp[61:]
    assert up[np.flatnonzero(out[:61])[0]] == pytest.approx(4.0)
    assert down[np.flatnonzero(out[61:])[-1]] == pytest.approx(2.0)


def test_first_order_response_is_exact_at_the_samples():
    tau = 0.15
    th = Thrusters(ThrusterParams(time_constant_s=tau))
    th.command(np.full(8, 50.0))
    dt, t = 0.01, 0.0
    for _ in range(30):
        f = th.step(dt)
        t += dt
        np.testing.assert_allclose(f, 50.0 * (1 - math.exp(-t / tau)), rtol=1e-12)
    # after one time constant: 63 %
    th.reset()
    th.command(np.full(8, 10.0))
    for _ in range(15):
        th.step(0.01)
    assert th.thrust_N[0] == pytest.approx(10 * (1 - math.exp(-1)), rel=1e-9)
    np.testing.assert_allclose(th.wrench_body(), th.B @ th.thrust_N)


def test_zero_time_constant_means_instant_thrust():
    th = Thrusters(ThrusterParams(time_constant_s=0.0))
    th.command(np.full(8, 30.0))
    np.testing.assert_allclose(th.step(0.01), 30.0)


def test_bad_thruster_parameters_are_rejected():
    with pytest.raises(ConfigError, match="stop_band_ratio must be in"):
        ThrusterParams(stop_band_ratio=1.5)
    with pytest.raises(ConfigError, match="unit vectors"):
        ThrusterParams(directions_body=((1.0, 1.0, 0.0),) * 8)
    with pytest.raises(ConfigError, match="as many directions and names"):
        ThrusterParams(names=("a",))
    with pytest.raises(ConfigError, match="dead_band_N must be in"):
        ThrusterParams(dead_band_N=200.0)
