import math

import numpy as np
import pytest

from pipevision.sim.plant.navigation import Navigation, NavigationConfig, _inv3, euler_rate_matrix
from pipevision.sim.plant.sensors import DvlConfig, GyroConfig, SensorSuite, SensorSuiteConfig
from pipevision.sim.plant.vehicle import VehicleModel
from pipevision.vehicle_params import VehicleParams

DT = 0.02  # navigation rate 50 Hz, vehicle integrated at 100 Hz


def _run(
    tau_fn, seconds, sensors_cfg, dvl_valid=lambda t: True, rpy0=(0.0, 0.0, 0.0), disturbance=None
):
    """Simulate the vehicle under tau_fn(t) (+ an unmodelled disturbance) and filter it.

    Returns per navigation step: time, true nu, estimated nu, velocity std, true and estimated
    rpy, true and estimated position, position std.
    """
    disturbance = np.zeros(6) if disturbance is None else disturbance
    p = VehicleParams()
    v = VehicleModel(p)
    v.reset((0.0, 0.0, 2.0), rpy0)
    s = SensorSuite(sensors_cfg)
    nav = Navigation(NavigationConfig.for_plant(p, sensors_cfg))
    nav.reset(np.array([0.0, 0.0, 2.0]), np.array(rpy0))
    rows = []
    for k in range(round(seconds / DT)):
        t = k * DT
        tau = np.asarray(tau_fn(t), dtype=float)
        nav.predict(DT, tau)
        g = s.gyro.sample(t, v.nu[3:])
        if g.valid:
            nav.update_gyro(g.value)
        a = s.ahrs.sample(t, v.rpy)
        if a.valid:
            nav.update_ahrs(a.value)
        if k % 5 == 0:
            d = s.depth.sample(t, v.p_ned[2])
            if d.valid:
                nav.update_depth(float(d.value[0]))
        if k % 10 == 0 and dvl_valid(t):
            r = s.dvl.sample(t, v.nu[:3], v.p_ned[2])
            if r.valid:
                nav.update_dvl(r.value)
        for _ in range(2):
            v.step((tau + disturbance).tolist(), DT / 2)
        e = nav.estimate()
        rows.append(
            (t + DT, v.nu, e.nu, e.velocity_std, v.rpy, e.rpy, v.p_ned, e.p_ned, e.position_std)
        )
    return rows


def _surge_push(t):
    return [60.0 if t < 10 else -30.0, 20.0, -19.62, 0.0, 0.0, 5.0 * math.sin(0.5 * t)]


NO_DROPOUTS = SensorSuiteConfig(dvl=DvlConfig(dropout_start_prob=0.0), seed=1)


def test_velocity_estimate_beats_the_raw_dvl():
    rows = _run(_surge_push, 20.0, NO_DROPOUTS, disturbance=np.array([8.0, -5, 0, 0, 0, 0]))
    err = np.array([r[2][:3] - r[1][:3] for r in rows[100:]])
    rms = np.sqrt((err**2).mean(axis=0))
    assert np.all(rms < NO_DROPOUTS.dvl.noise_std_m_s)  # filtered below the DVL noise
    assert np.abs(err.mean(axis=0)).max() < 2e-3  # DVL removes the disturbance's bias


def test_dvl_dropout_is_bridged_by_the_model_and_recovered():
    """An 8 s DVL dropout: the estimate coasts on the model, uncertainty grows, then shrinks."""
    dist = np.array([6.0, 0, 0, 0, 0, 0])  # unmodelled: the estimate drifts when blind

    def dvl_valid(t):
        return not 6.0 <= t < 14.0

    rows = _run(_surge_push, 24.0, NO_DROPOUTS, dvl_valid=dvl_valid, disturbance=dist)
    t = np.array([r[0] for r in rows])
    err = np.array([abs(r[2][0] - r[1][0]) for r in rows])
    std = np.array([r[3][0] for r in rows])
    before, during, after = (t > 4) & (t < 6), (t > 12) & (t < 14), (t > 20)
    assert std[during].min() > 2 * std[before].max()  # the filter knows it is blind
    assert err[during].max() > 3 * err[before].max()  # and it is: the disturbance is unseen
    assert err[during].max() < 0.05  # but the model bridges the gap
    assert err[after].max() < 2 * err[before].max() + 1e-3  # recovered after the dropout
    assert std[after].max() < 1.5 * std[before].max()


def test_without_dvl_the_estimate_is_dead_reckoning_of_the_commands():
    no_dvl = SensorSuiteConfig(dvl=DvlConfig(enabled=False), seed=1)
    dist = np.array([10.0, 0, 0, 0, 0, 0])
    rows = _run(_surge_push, 20.0, no_dvl, disturbance=dist)
    err = np.array([r[2][0] - r[1][0] for r in rows])
    # steady-state bias of the unseen 10 N: du solves (d_l + 2 d_q u) du = 10 N, order 0.03 m/s
    assert abs(err[-1]) > 0.02
    # the stable damping bounds the uncertainty, but far above the DVL-aided level
    std_no_dvl = rows[-1][3][0]
    std_dvl = _run(_surge_push, 20.0, NO_DROPOUTS, disturbance=dist)[-1][3][0]
    assert std_no_dvl > 3 * std_dvl


def test_attitude_tracks_yaw_across_the_wrap():
    def spin(t):
        return [0.0, 0.0, -19.62, 0.0, 0.0, 30.0]

    cfg = SensorSuiteConfig(seed=2)
    rows = _run(spin, 30.0, cfg, rpy0=(0.0, 0.0, 2.5))
    yaw_true = np.array([r[4][2] for r in rows])
    yaw_est = np.array([r[5][2] for r in rows])
    wrapped = np.abs(np.diff(yaw_true)) > math.pi
    assert wrapped.sum() >= 1  # the true yaw crossed +-pi
    err = np.array(
        [math.remainder(a - b, 2 * math.pi) for a, b in zip(yaw_est, yaw_true, strict=True)]
    )
    assert np.abs(err).max() < 0.03
    assert np.all(np.abs(yaw_est) <= math.pi + 1e-9)


def test_yaw_rate_filter_is_smoother_than_the_gyro():
    noisy = SensorSuiteConfig(gyro=GyroConfig(noise_std_rad_s=0.03), seed=4)
    rows = _run(_surge_push, 20.0, noisy)
    err = np.array([r[2][5] - r[1][5] for r in rows[100:]])
    assert np.sqrt(np.mean(err**2)) < 0.5 * 0.03


def test_depth_is_observed_but_horizontal_position_is_dead_reckoned():
    rows = _run(_surge_push, 20.0, NO_DROPOUTS)
    z_err = abs(rows[-1][7][2] - rows[-1][6][2])
    assert z_err < 0.02
    xy_std = np.array([r[8][:2] for r in rows])
    assert np.all(np.diff(xy_std, axis=0) >= -1e-12)  # only grows
    assert xy_std[-1].min() > 5 * rows[-1][8][2]  # far less certain than depth
    xy_err = np.abs(rows[-1][7][:2] - rows[-1][6][:2])
    assert xy_err.max() < 0.3  # DVL-aided dead reckoning over 20 s


def test_euler_rate_matrix_matches_the_quaternion_kinematics():
    rng = np.random.default_rng(0)
    v = VehicleModel(VehicleParams())
    for _ in range(10):
        rpy = rng.uniform([-0.5, -0.5, -3.0], [0.5, 0.5, 3.0])
        omega = rng.normal(size=3) * 0.3
        v.reset((0.0, 0.0, 2.0), rpy, np.concatenate([np.zeros(3), omega]))
        h = 1e-5
        x = v.x
        q_dot = np.array(v.derivative(x, [0.0] * 6)[3:7])
        v.set_x(x[:3] + (np.array(x[3:7]) + h * q_dot).tolist() + x[7:])
        rpy_fd = (v.rpy - rpy) / h
        np.testing.assert_allclose(euler_rate_matrix(rpy[0], rpy[1]) @ omega, rpy_fd, atol=1e-4)


def test_small_inverse_matches_numpy():
    rng = np.random.default_rng(1)
    for _ in range(10):
        A = rng.normal(size=(3, 3))
        A = A @ A.T + np.eye(3) * 0.1
        np.testing.assert_allclose(_inv3(A), np.linalg.inv(A), rtol=1e-10, atol=1e-12)


def test_config_for_plant_copies_the_vehicle_model():
    p = VehicleParams(mass_kg=450.0)
    c = NavigationConfig.for_plant(p, SensorSuiteConfig())
    assert c.mass_diag[0] == pytest.approx(450.0 + p.added_mass[0])
    assert c.net_weight_N == pytest.approx(p.weight_N - p.buoyancy_N)
