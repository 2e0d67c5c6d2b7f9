"""Line trackers: angle wrap-around, gates, life counters, coasting, alpha-beta vs Kalman."""

from __future__ import annotations

import numpy as np
import pytest

from pipevision.errors import ConfigError
from pipevision.transforms import wrap_pi
from pipevision.vision.edges.find import Line2D, PipeLines
from pipevision.vision.edges.line_filters import (
    AlphaBetaLineTracker,
    KalmanLineTracker,
    LineTrackerConfig,
    PipeLinesTracker,
    line_to_theta_rho,
    theta_rho_to_line,
)

REF = np.array([646.0, 482.0])
TRACKERS = [AlphaBetaLineTracker, KalmanLineTracker]


def test_theta_rho_round_trip_and_wrap():
    rng = np.random.default_rng(0)
    for _ in range(20):
        th, rho = rng.uniform(-np.pi, np.pi), rng.uniform(-300, 300)
        line = theta_rho_to_line(th, rho, REF)
        assert np.hypot(line[0], line[1]) == pytest.approx(1.0)
        th2, rho2 = line_to_theta_rho(line * 3.0, REF)  # scale does not matter
        assert wrap_pi(th2 - th) == pytest.approx(0.0, abs=1e-12)
        assert rho2 == pytest.approx(rho)
    assert wrap_pi(np.pi + 0.1) == pytest.approx(-np.pi + 0.1)
    assert wrap_pi(-np.pi) == pytest.approx(np.pi)


@pytest.mark.parametrize("cls", TRACKERS)
def test_tracks_a_line_rotating_through_pi(cls):
    tr = cls(LineTrackerConfig(), REF)
    rng = np.random.default_rng(1)
    errs = []
    for i in range(60):
        th = np.pi - 0.15 + 0.005 * i  # crosses +pi -> -pi at i = 30
        z = theta_rho_to_line(th + rng.normal(0, 1e-3), 50.0 + rng.normal(0, 0.3), REF)
        out = tr.update(z, dt=0.1)
        assert out.accepted, i  # never rejected by the gate at the wrap
        if i >= 5:
            th_est, _ = line_to_theta_rho(out.line, REF)
            errs.append(abs(wrap_pi(th_est - th)))
    assert max(errs) < np.radians(0.5)


@pytest.mark.parametrize("cls", TRACKERS)
def test_life_cycle_confirm_coast_lose(cls):
    cfg = LineTrackerConfig(n_confirm=3, max_coast=4)
    tr = cls(cfg, REF)
    z = theta_rho_to_line(0.3, 10.0, REF)
    assert tr.update(None).status == "none"
    statuses = [tr.update(z, 0.1).status for _ in range(3)]
    assert statuses == ["tentative", "tentative", "confirmed"]
    coast = [tr.update(None, 0.1) for _ in range(4)]
    assert all(c.status == "coasting" and c.valid for c in coast)
    assert [c.misses for c in coast] == [1, 2, 3, 4]
    lost = tr.update(None, 0.1)
    assert lost.status == "lost" and not lost.valid
    assert tr.update(z, 0.1).status == "tentative"  # a new track


@pytest.mark.parametrize("cls", TRACKERS)
def test_gate_rejects_a_jump_and_a_tentative_track_dies(cls):
    tr = cls(LineTrackerConfig(gate_rho_px=10.0), REF)
    z = theta_rho_to_line(1.0, 0.0, REF)
    for _ in range(5):
        tr.update(z, 0.1)
    jump = tr.update(theta_rho_to_line(1.0, 40.0, REF), 0.1)
    assert not jump.accepted and jump.status == "coasting"
    _, rho = line_to_theta_rho(jump.line, REF)
    assert abs(rho) < 1.0  # the estimate stays on the old line
    flipped = tr.update(theta_rho_to_line(1.0 + np.pi, 0.0, REF), 0.1)  # opposite sign
    assert not flipped.accepted
    fresh = cls(LineTrackerConfig(), REF)
    fresh.update(z, 0.1)
    assert fresh.update(None, 0.1).status == "lost"  # unconfirmed tracks do not coast


def _noisy_sequence(seed, n=200, dt=1 / 30):
    rng = np.random.default_rng(seed)
    t = np.arange(n) * dt
    th = 0.4 + 0.3 * np.sin(0.8 * t)
    rho = 80.0 * np.sin(0.5 * t)
    z_th = th + rng.normal(0, np.radians(0.1), n)
    z_rho = rho + rng.normal(0, 0.5, n)
    return th, rho, z_th, z_rho, dt


def test_kalman_beats_alpha_beta_on_noisy_lines():
    th, rho, z_th, z_rho, dt = _noisy_sequence(2)
    rms = {}
    for cls in TRACKERS:
        tr = cls(LineTrackerConfig(), REF)
        e = []
        for i in range(len(th)):
            out = tr.update(theta_rho_to_line(z_th[i], z_rho[i], REF), dt)
            assert out.accepted
            if i > 20:
                e.append(line_to_theta_rho(out.line, REF)[1] - rho[i])
        rms[cls.__name__] = float(np.sqrt(np.mean(np.square(e))))
    raw = float(np.sqrt(np.mean((z_rho - rho)[21:] ** 2)))
    assert rms["KalmanLineTracker"] < raw  # filters the noise
    assert rms["KalmanLineTracker"] < rms["AlphaBetaLineTracker"]


def _lines(th_up, th_lo, rho_up, rho_lo, terms=()):
    def l2d(line):
        return Line2D(line, np.zeros((2, 2)), 50, 0.1, 30.0)

    return PipeLines(
        l2d(theta_rho_to_line(th_up, rho_up, REF)),
        l2d(theta_rho_to_line(th_lo, rho_lo, REF)),
        tuple(l2d(theta_rho_to_line(*t, REF)) for t in terms),
        20.0,
    )


def test_pipe_lines_tracker_matches_unordered_terminals():
    tr = PipeLinesTracker(REF, kind="alpha_beta")
    ends = [(0.0, 200.0), (np.pi, 200.0)]
    for i in range(4):
        order = ends if i % 2 == 0 else ends[::-1]
        out = tr.update(_lines(1.6, -1.5, -10.0, -10.0, order), 0.1)
    assert all(out[k].status == "confirmed" for k in ("upper", "lower", "end_a", "end_b"))
    th_a = line_to_theta_rho(out["end_a"].line, REF)[0]
    th_b = line_to_theta_rho(out["end_b"].line, REF)[0]
    assert abs(wrap_pi(th_a - th_b)) == pytest.approx(np.pi, abs=1e-6)
    out = tr.update(None, 0.1)
    assert out["upper"].status == "coasting"
    with pytest.raises(ConfigError, match="tracker kind"):
        PipeLinesTracker(REF, kind="particle")
