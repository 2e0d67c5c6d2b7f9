"""Filters of image lines across frames: per camera and per line (upper, lower, two ends).

A signed line (the pipe on its positive side) is held as (theta, rho): its unit normal
(cos theta, sin theta) and its signed distance rho from a reference pixel x_ref (the image
centre, so that rho does not swing with theta as it would about the image corner):
l(x) = cos(theta) (u - u_ref) + sin(theta) (v - v_ref) - rho. Because the line is signed,
theta covers the full circle (-pi, pi] and every innovation in theta is wrapped into it
(MARIS did not wrap, so a line near theta = +-pi jumped).

Two filters with the same interface, both constant-velocity in (theta, rho):

- `AlphaBetaLineTracker`: MARIS' alpha-beta filter (alpha 0.5, beta 0.1), fixed gates.
- `KalmanLineTracker`: filterpy's KalmanFilter with white-noise acceleration and a
  Mahalanobis gate (chi-square, 2 degrees of freedom) plus the same fixed gates.

Life cycle (MARIS): a track is "tentative" until `n_confirm` hits, then "confirmed"; a miss
(no line, or the line fails the gate) makes a confirmed track "coasting" on its prediction
for up to `max_coast` frames, after which it is "lost" and the next line starts a new track.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipevision.errors import ArgumentError, ConfigError
from pipevision.transforms import wrap_pi


@dataclass(frozen=True)
class LineTrackerConfig:
    """Gates, life counters and filter gains."""

    alpha: float = 0.5  # alpha-beta position gain (MARIS)
    beta: float = 0.1  # alpha-beta rate gain (MARIS)
    gate_theta_deg: float = 5.0  # largest accepted |theta innovation| [deg]
    gate_rho_px: float = 25.0  # largest accepted |rho innovation| [px]
    n_confirm: int = 3  # hits before a track is confirmed (MARIS: 3)
    max_coast: int = 15  # frames a confirmed track coasts without a line (MARIS: 15)
    sigma_theta_deg: float = 0.1  # Kalman: measurement noise of theta [deg]
    sigma_rho_px: float = 0.5  # Kalman: measurement noise of rho [px]
    accel_theta_deg: float = 20.0  # Kalman: white-noise angular acceleration [deg / s^2]
    accel_rho_px: float = 50.0  # Kalman: white-noise acceleration of rho [px / s^2]
    gate_chi2: float = 13.8  # Kalman: Mahalanobis gate (chi-square 2 dof, 99.9%)

    def __post_init__(self) -> None:
        if not (0 < self.alpha <= 1 and 0 <= self.beta <= 2):
            raise ConfigError(
                f"alpha in (0, 1], beta in [0, 2] needed, got {self.alpha}, {self.beta}"
            )
        if self.n_confirm < 1 or self.max_coast < 0:
            raise ConfigError(
                f"n_confirm >= 1, max_coast >= 0 needed, got {self.n_confirm}, {self.max_coast}"
            )


def line_to_theta_rho(line: np.ndarray, ref_uv: np.ndarray) -> tuple[float, float]:
    """(theta [rad], rho [px]) of a signed line (a, b, c) about the reference pixel."""
    a, b, c = np.asarray(line, dtype=float).reshape(3) / np.hypot(line[0], line[1])
    return float(np.arctan2(b, a)), float(-(a * ref_uv[0] + b * ref_uv[1] + c))


def theta_rho_to_line(theta: float, rho: float, ref_uv: np.ndarray) -> np.ndarray:
    """(3,) signed line (a, b, c), a^2 + b^2 = 1, from (theta, rho) about the reference pixel."""
    a, b = np.cos(theta), np.sin(theta)
    return np.array([a, b, -rho - a * ref_uv[0] - b * ref_uv[1]])


@dataclass(frozen=True)
class TrackedLine:
    """A tracker's output for one frame."""

    line: np.ndarray | None  # (3,) filtered signed line; None while there is no track
    status: str  # "none", "tentative", "confirmed", "coasting" or "lost"
    hits: int  # consecutive-ish hits of the track
    misses: int  # frames since the last accepted line
    accepted: bool  # this frame's line passed the gate and updated the track

    @property
    def valid(self) -> bool:
        """True when the line can be used: confirmed or coasting."""
        return self.status in ("confirmed", "coasting")


class _LineTrack:
    """Shared life cycle of a line track; subclasses filter (theta, rho).

    `cfg`: gates, gains, noise levels and life counters; `ref_uv` (2,): the reference pixel
    of rho (the image centre) [px].
    """

    def __init__(self, cfg: LineTrackerConfig | None = None, ref_uv=(0.0, 0.0)) -> None:
        self.cfg = cfg or LineTrackerConfig()
        self.ref_uv = np.asarray(ref_uv, dtype=float).reshape(2)
        self.hits = 0
        self.misses = 0
        self.active = False

    def update(self, line: np.ndarray | None, dt: float = 1.0) -> TrackedLine:
        """Advance by dt [s] and fold in this frame's line (None: not seen)."""
        if dt <= 0:
            raise ArgumentError(f"dt must be positive, got {dt}")
        cfg = self.cfg
        accepted = False
        if self.active:
            self._predict(dt)
        z = None if line is None else np.array(line_to_theta_rho(line, self.ref_uv))
        if z is not None and not self.active:
            self._start(z)
            self.active, self.hits, self.misses, accepted = True, 1, 0, True
        elif z is not None and self._gate(z):
            self._correct(z, dt)
            self.hits, self.misses, accepted = self.hits + 1, 0, True
        if self.active and not accepted:
            self.misses += 1
            confirmed = self.hits >= cfg.n_confirm
            if not confirmed or self.misses > cfg.max_coast:
                self.active = False
                status = "lost"
                if z is not None:  # a line that failed the gate of a dead track starts anew
                    self._start(z)
                    self.active, self.hits, self.misses, accepted = True, 1, 0, True
                    status = "tentative" if cfg.n_confirm > 1 else "confirmed"
                return self._out(status, accepted)
            return self._out("coasting", accepted)
        if not self.active:
            return TrackedLine(None, "none", 0, self.misses, False)
        return self._out("confirmed" if self.hits >= cfg.n_confirm else "tentative", accepted)

    def predict_line(self, dt: float = 1.0) -> np.ndarray | None:
        """(3,) the line predicted dt [s] ahead (the state is not changed); None without a track."""
        if not self.active:
            return None
        (th, rho), (d_th, d_rho) = self._state_rates()
        return theta_rho_to_line(float(wrap_pi(th + d_th * dt)), rho + d_rho * dt, self.ref_uv)

    def _out(self, status: str, accepted: bool) -> TrackedLine:
        th, rho = self.state
        line = theta_rho_to_line(th, rho, self.ref_uv) if self.active or status == "lost" else None
        return TrackedLine(line, status, self.hits, self.misses, accepted)

    def _fixed_gate(self, z: np.ndarray) -> bool:
        th, rho = self.state
        gate_th, gate_rho = np.radians(self.cfg.gate_theta_deg), self.cfg.gate_rho_px
        return abs(float(wrap_pi(z[0] - th))) <= gate_th and abs(z[1] - rho) <= gate_rho

    @property
    def state(self) -> tuple[float, float]:
        """(theta [rad], rho [px]) of the current estimate."""
        return self._state_rates()[0]

    def _gate(self, z: np.ndarray) -> bool:
        return self._fixed_gate(z)

    # a filter's own: its estimate and rates, its start, prediction and correction
    def _state_rates(self) -> tuple[tuple[float, float], tuple[float, float]]:
        raise NotImplementedError

    def _start(self, z: np.ndarray) -> None:
        raise NotImplementedError

    def _predict(self, dt: float) -> None:
        raise NotImplementedError

    def _correct(self, z: np.ndarray, dt: float) -> None:
        raise NotImplementedError


class AlphaBetaLineTracker(_LineTrack):
    """MARIS' alpha-beta filter on (theta, rho) and their rates, with the wrap-around handled."""

    def __init__(self, cfg: LineTrackerConfig | None = None, ref_uv=(0.0, 0.0)) -> None:
        super().__init__(cfg, ref_uv)
        self.x = np.zeros(2)  # (theta, rho)
        self.v = np.zeros(2)  # their rates [rad/s, px/s]

    def _state_rates(self) -> tuple[tuple[float, float], tuple[float, float]]:
        (th, rho), (d_th, d_rho) = self.x.tolist(), self.v.tolist()
        return (th, rho), (d_th, d_rho)

    def _start(self, z: np.ndarray) -> None:
        self.x = z.copy()
        self.v = np.zeros(2)

    def _predict(self, dt: float) -> None:
        self.x = self.x + self.v * dt
        self.x[0] = wrap_pi(self.x[0])

    def _correct(self, z: np.ndarray, dt: float) -> None:
        r = z - self.x
        r[0] = wrap_pi(r[0])
        self.x = self.x + self.cfg.alpha * r
        self.x[0] = wrap_pi(self.x[0])
        self.v = self.v + self.cfg.beta / dt * r


class KalmanLineTracker(_LineTrack):
    """Constant-velocity Kalman filter (filterpy) on (theta, rho) with a Mahalanobis gate."""

    def __init__(self, cfg: LineTrackerConfig | None = None, ref_uv=(0.0, 0.0)) -> None:
        super().__init__(cfg, ref_uv)
        from filterpy.kalman import KalmanFilter  # on first use: it pulls in scipy.stats

        kf = KalmanFilter(dim_x=4, dim_z=2)  # x = (theta, theta_dot, rho, rho_dot)
        kf.H = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0]])
        c = self.cfg
        kf.R = np.diag([np.radians(c.sigma_theta_deg) ** 2, c.sigma_rho_px**2])
        self.kf = kf

    def _state_rates(self) -> tuple[tuple[float, float], tuple[float, float]]:
        th, d_th, rho, d_rho = self.kf.x[:, 0].tolist()
        return (th, rho), (d_th, d_rho)

    def _start(self, z: np.ndarray) -> None:
        kf = self.kf
        kf.x = np.array([[z[0]], [0.0], [z[1]], [0.0]])
        # the measurement's variances on theta and rho, wide ones on their rates
        kf.P = np.diag([kf.R[0, 0], np.radians(10.0) ** 2, kf.R[1, 1], 100.0**2])

    def _predict(self, dt: float) -> None:
        kf, c = self.kf, self.cfg
        F1 = np.array([[1.0, dt], [0.0, 1.0]])
        kf.F = np.kron(np.eye(2), F1)
        q1 = np.array([[dt**4 / 4, dt**3 / 2], [dt**3 / 2, dt**2]])
        kf.Q = np.kron(np.diag([np.radians(c.accel_theta_deg) ** 2, c.accel_rho_px**2]), q1)
        kf.predict()
        kf.x[0, 0] = wrap_pi(kf.x[0, 0])

    def _unwrapped(self, z: np.ndarray) -> np.ndarray:
        """Z with theta moved by 2 pi to within pi of the prediction (filterpy does not wrap)."""
        th = self.kf.x[0, 0]
        return np.array([th + wrap_pi(z[0] - th), z[1]])

    def _gate(self, z: np.ndarray) -> bool:
        if not self._fixed_gate(z):
            return False
        kf = self.kf
        y = self._unwrapped(z) - (kf.H @ kf.x).ravel()
        S = kf.H @ kf.P @ kf.H.T + kf.R
        return float(y @ np.linalg.solve(S, y)) <= self.cfg.gate_chi2

    def _correct(self, z: np.ndarray, dt: float) -> None:
        self.kf.update(self._unwrapped(z).reshape(2, 1))
        self.kf.x[0, 0] = wrap_pi(self.kf.x[0, 0])


LINE_NAMES = ("upper", "lower", "end_a", "end_b")


class PipeLinesTracker:
    """The four line tracks of one camera: upper and lower limbs, and two terminals.

    Limbs are fed by name; terminals (unordered) are matched to the two end tracks by the
    smaller innovation. `kind` is "alpha_beta" (MARIS) or "kalman".

    Args:
        ref_uv: (2,) the camera's image centre [px], the reference of rho.
        cfg: gates, gains and life counters.
        kind: filter type.
    """

    def __init__(self, ref_uv, cfg: LineTrackerConfig | None = None, kind: str = "kalman") -> None:
        cls = {"alpha_beta": AlphaBetaLineTracker, "kalman": KalmanLineTracker}.get(kind)
        if cls is None:
            raise ConfigError(f"tracker kind {kind!r} unknown; expected 'alpha_beta' or 'kalman'")
        self.tracks = {name: cls(cfg, ref_uv) for name in LINE_NAMES}

    def update(self, lines, dt: float = 1.0) -> dict[str, TrackedLine]:
        """Fold in one frame's `PipeLines` (or None) after dt [s]; the tracked lines by name."""
        up = None if lines is None else lines.upper.line
        lo = None if lines is None else lines.lower.line
        terms = [] if lines is None else [t.line for t in lines.terminals]
        out = {"upper": self.tracks["upper"].update(up, dt)}
        out["lower"] = self.tracks["lower"].update(lo, dt)
        ta, tb = self.tracks["end_a"], self.tracks["end_b"]
        pair = (*terms, None, None)[:2]  # the strongest two, kept or swapped: the cheaper

        def cost(z: tuple[np.ndarray | None, ...]) -> float:
            pairs = zip((ta, tb), z, strict=True)
            return sum(self._cost(tr, ln) for tr, ln in pairs if ln is not None)

        za, zb = min((pair, pair[::-1]), key=cost)
        out["end_a"] = ta.update(za, dt)
        out["end_b"] = tb.update(zb, dt)
        return out

    def predict(self, dt: float = 1.0) -> dict[str, np.ndarray | None]:
        """The four lines predicted dt [s] ahead, by name (None: no track); no state change."""
        return {name: tr.predict_line(dt) for name, tr in self.tracks.items()}

    @staticmethod
    def _cost(track: _LineTrack, line: np.ndarray) -> float:
        if not track.active:
            return 1e6
        z = line_to_theta_rho(line, track.ref_uv)
        th, rho = track.state
        return abs(float(wrap_pi(z[0] - th))) * 100.0 + abs(z[1] - rho)
