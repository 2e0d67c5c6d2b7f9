import math

import numpy as np
import pytest

from pipevision.errors import ConfigError
from pipevision.sim.plant.sensors import (
    AhrsConfig,
    DepthConfig,
    Dvl,
    DvlConfig,
    GyroConfig,
    LowPassFilter,
    SensorSuite,
    SensorSuiteConfig,
)

WC = 50.0  # the MARIS cut-off [rad/s]


def _measured_gain(filt: LowPassFilter, omega: float, periods: int = 30) -> float:
    """Amplitude ratio of the filter's steady-state response to a unit sinusoid."""
    n = int(round(periods * 2 * math.pi / omega / filt.dt))
    t = np.arange(n) * filt.dt
    x = np.sin(omega * t)
    filt.reset(0.0)
    y = np.array([float(filt.update(xi)) for xi in x])
    tail = slice(n // 2, n)  # after the transient (5 time constants << n/2 samples)
    # project on sin and cos over whole periods: amplitude of the fundamental
    s, c = np.sin(omega * t[tail]), np.cos(omega * t[tail])
    a = 2 * np.mean(y[tail] * s)
    b = 2 * np.mean(y[tail] * c)
    return math.hypot(a, b)


@pytest.mark.parametrize("omega", [WC / 4, WC, 2 * WC, 4 * WC])
def test_filter_attenuates_as_its_cutoff_says(omega):
    """At 1 kHz the discrete filter is the continuous one: |H| = 1/sqrt(1 + (w/wc)^2)."""
    filt = LowPassFilter(WC, 1e-3)
    g = _measured_gain(filt, omega)
    assert g == pytest.approx(LowPassFilter.continuous_gain(omega, WC), rel=0.01)
    assert g == pytest.approx(filt.gain(omega), rel=2e-3)


def test_filter_gain_at_the_cutoff_is_minus_3_db():
    filt = LowPassFilter(WC, 1e-3)
    assert 20 * math.log10(_measured_gain(filt, WC)) == pytest.approx(-3.01, abs=0.1)


def test_filter_at_the_plant_gyro_rate_matches_its_discrete_response():
    """At 100 Hz the response departs from the continuous one; `gain` predicts it."""
    filt = LowPassFilter(WC, 0.01)
    for omega in (WC, 2 * WC, 4 * WC):
        assert _measured_gain(filt, omega, periods=60) == pytest.approx(filt.gain(omega), rel=0.01)
    gains = [filt.gain(w) for w in (1.0, WC, 2 * WC, 4 * WC, 300.0)]
    assert gains[0] == pytest.approx(1.0, abs=1e-3)
    assert all(a > b for a, b in zip(gains, gains[1:], strict=False))


def test_filter_reduces_white_noise_variance_by_a_over_2_minus_a():
    filt = LowPassFilter(WC, 0.01, np.zeros(3))
    x = np.random.default_rng(0).standard_normal((40000, 3))
    y = np.array([filt.update(xi).copy() for xi in x])[200:]
    a = filt.alpha
    np.testing.assert_allclose(y.var(axis=0), a / (2 - a), rtol=0.05)


def test_filter_rejects_bad_arguments():
    with pytest.raises(ConfigError, match="cutoff_rad_s > 0"):
        LowPassFilter(0.0, 0.01)


def test_dvl_dropouts_come_in_bursts_of_the_configured_length():
    cfg = DvlConfig(noise_std_m_s=0.0, dropout_start_prob=0.05, dropout_mean_samples=4.0)
    dvl = Dvl(cfg, np.random.default_rng(1))
    valid = np.array([dvl.sample(0.0, np.zeros(3), 2.0).valid for _ in range(40000)])
    bad = ~valid
    p_end = 1.0 / cfg.dropout_mean_samples
    assert bad.mean() == pytest.approx(0.05 / (0.05 + p_end), rel=0.1)
    lengths, run = [], 0
    for b in bad:
        if b:
            run += 1
        elif run:
            lengths.append(run)
            run = 0
    assert len(lengths) > 300
    assert np.mean(lengths) == pytest.approx(cfg.dropout_mean_samples, rel=0.1)


def test_dvl_loses_bottom_lock_outside_its_altitude_window():
    dvl = Dvl(DvlConfig(dropout_start_prob=0.0, floor_depth_m=4.0), np.random.default_rng(0))
    assert dvl.sample(0.0, np.zeros(3), 2.0).valid  # 2 m altitude
    r = dvl.sample(0.0, np.zeros(3), 3.9)  # 0.1 m off the floor
    assert not r.valid and np.all(np.isnan(r.value))


def test_noise_levels_match_the_configuration():
    cfg = SensorSuiteConfig(
        dvl=DvlConfig(noise_std_m_s=0.01, dropout_start_prob=0.0),
        gyro=GyroConfig(noise_std_rad_s=0.02, bias_rad_s=(0.001, 0.0, -0.002)),
        depth=DepthConfig(noise_std_m=0.03),
        ahrs=AhrsConfig(noise_std_rad=(0.001, 0.002, 0.004)),
        seed=5,
    )
    s = SensorSuite(cfg)
    v, w = np.array([0.1, -0.2, 0.05]), np.array([0.01, 0.02, -0.03])
    dvl = np.array([s.dvl.sample(0, v, 2.0).value for _ in range(5000)])
    gyro = np.array([s.gyro.sample(0, w).value for _ in range(5000)])
    depth = np.array([s.depth.sample(0, 2.0).value[0] for _ in range(5000)])
    ahrs = np.array([s.ahrs.sample(0, np.array([0.1, 0.2, 0.3])).value for _ in range(5000)])
    np.testing.assert_allclose(dvl.std(axis=0), 0.01, rtol=0.05)
    np.testing.assert_allclose(dvl.mean(axis=0), v, atol=1e-3)
    np.testing.assert_allclose(gyro.std(axis=0), 0.02, rtol=0.05)
    np.testing.assert_allclose(gyro.mean(axis=0), w + [0.001, 0.0, -0.002], atol=1.5e-3)
    assert depth.std() == pytest.approx(0.03, rel=0.05)
    np.testing.assert_allclose(ahrs.std(axis=0), [0.001, 0.002, 0.004], rtol=0.05)


def test_ahrs_yaw_is_wrapped():
    s = SensorSuite(SensorSuiteConfig(ahrs=AhrsConfig(noise_std_rad=(0.0, 0.0, 0.05))))
    yaws = np.array([s.ahrs.sample(0, np.array([0.0, 0.0, math.pi])).value[2] for _ in range(500)])
    assert np.all(np.abs(yaws) <= math.pi)
    assert np.any(yaws > 3.0) and np.any(yaws < -3.0)  # both sides of the cut


def test_disabled_sensors_give_invalid_nan_readings():
    off = SensorSuiteConfig(
        dvl=DvlConfig(enabled=False),
        ahrs=AhrsConfig(enabled=False),
        gyro=GyroConfig(enabled=False),
        depth=DepthConfig(enabled=False),
    )
    s = SensorSuite(off)
    for r in (
        s.dvl.sample(1.0, np.zeros(3), 2.0),
        s.ahrs.sample(1.0, np.zeros(3)),
        s.gyro.sample(1.0, np.zeros(3)),
        s.depth.sample(1.0, 2.0),
    ):
        assert not r.valid and np.all(np.isnan(r.value)) and r.t_s == 1.0


def test_switching_one_sensor_off_leaves_the_others_noise_unchanged():
    on = SensorSuite(SensorSuiteConfig(seed=3))
    off = SensorSuite(SensorSuiteConfig(dvl=DvlConfig(enabled=False), seed=3))
    for _ in range(50):
        on.dvl.sample(0, np.zeros(3), 2.0)
        off.dvl.sample(0, np.zeros(3), 2.0)
        np.testing.assert_array_equal(
            on.gyro.sample(0, np.zeros(3)).value, off.gyro.sample(0, np.zeros(3)).value
        )
