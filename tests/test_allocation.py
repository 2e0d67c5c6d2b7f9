import numpy as np
import pytest

from pipevision.control.allocation import PriorityAllocator
from pipevision.errors import ConfigError
from pipevision.vehicle_params import ThrusterParams, configuration_matrix

P = ThrusterParams(max_thrust_N=100.0, max_reverse_thrust_N=100.0)
B = configuration_matrix(P)
CONTROLLED = [0, 1, 2, 5]  # X Y Z N


@pytest.fixture
def alloc():
    return PriorityAllocator(B, P.f_min, P.f_max)


def test_feasible_requests_are_met_exactly(alloc):
    rng = np.random.default_rng(0)
    for _ in range(20):
        tau = np.zeros(6)
        tau[CONTROLLED] = rng.uniform(-1, 1, 4) * [60.0, 60.0, 100.0, 30.0]
        f = alloc.allocate(tau)
        np.testing.assert_allclose(alloc.achieved(f)[CONTROLLED], tau[CONTROLLED], atol=1e-9)
        assert np.all(f <= P.f_max + 1e-9) and np.all(f >= P.f_min - 1e-9)


def test_heave_is_shared_equally_by_the_vertical_thrusters(alloc):
    f = alloc.allocate(np.array([0, 0, 120.0, 0, 0, 0]))
    np.testing.assert_allclose(f[4:], 30.0)
    np.testing.assert_allclose(f[:4], 0.0, atol=1e-12)


def test_torque_is_kept_when_the_forces_saturate(alloc):
    tau = np.array([1000.0, 300.0, 0.0, 0.0, 0.0, 60.0])
    f = alloc.allocate(tau)
    out = alloc.achieved(f)
    assert out[5] == pytest.approx(60.0, abs=1e-9)  # the torque request, in full
    assert out[0] < 1000.0  # the force could not be met ...
    assert np.max(np.abs(f)) == pytest.approx(100.0)  # ... because a thruster saturated
    assert out[1] / out[0] == pytest.approx(0.3, rel=1e-9)  # and its direction is kept
    assert np.all(np.abs(f) <= 100.0 + 1e-9)


def test_naive_allocation_would_lose_the_torque():
    """Pseudo-inverse then clipping: the yaw torque is lost along with the force."""
    tau = np.array([1000.0, 300.0, 0.0, 0.0, 0.0, 60.0])
    f_naive = np.clip(np.linalg.pinv(B[CONTROLLED]) @ tau[CONTROLLED], -100, 100)
    assert abs((B @ f_naive)[5] - 60.0) > 5.0
    f = PriorityAllocator(B, P.f_min, P.f_max).allocate(tau)
    assert (B @ f)[5] == pytest.approx(60.0)


def test_torque_beyond_capacity_is_scaled_not_clipped(alloc):
    f = alloc.allocate(np.array([0.0, 0.0, 0.0, 0.0, 0.0, 1000.0]))
    out = alloc.achieved(f)
    n_max = 4 * 100.0 * abs(B[5, 0])
    assert out[5] == pytest.approx(n_max)
    np.testing.assert_allclose(out[[0, 1, 2]], 0.0, atol=1e-9)


def test_random_large_requests_stay_within_the_limits():
    rng = np.random.default_rng(1)
    alloc = PriorityAllocator(B, -np.full(8, 70.0), np.full(8, 100.0))
    for _ in range(50):
        tau = np.zeros(6)
        tau[CONTROLLED] = rng.normal(size=4) * [400.0, 400.0, 600.0, 300.0]
        f = alloc.allocate(tau)
        assert np.all(f <= 100.0 + 1e-9) and np.all(f >= -70.0 - 1e-9)
        out = alloc.achieved(f)
        # the heave level uses its own thrusters: it is met whenever feasible on its own
        if abs(tau[2]) <= 4 * 70.0:
            assert out[2] == pytest.approx(tau[2], abs=1e-6)
        # never more torque than asked, never the wrong sign
        assert abs(out[5]) <= abs(tau[5]) + 1e-9 and out[5] * tau[5] >= -1e-9


def test_allocator_rejects_bad_set_ups():
    with pytest.raises(ConfigError, match=r"B must be \(6, n\)"):
        PriorityAllocator(np.zeros((3, 8)), P.f_min, P.f_max)
    with pytest.raises(ConfigError, match="distinct rows"):
        PriorityAllocator(B, P.f_min, P.f_max, levels=((5,), (5, 0)))
    with pytest.raises(ConfigError, match="zero thrust is feasible"):
        PriorityAllocator(B, np.full(8, 1.0), P.f_max)
