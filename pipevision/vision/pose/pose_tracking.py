"""Pipe pose trackers (filterpy Kalman filters): the end in `cam` (cTl), the grasp in `vehicle`.

The two trackers of MARIS: cTl (the pipe's end in the camera) and vTg (the grasp in the vehicle).

Both track a point p and the unit axis direction u, with a constant-position model: between
frames the (static) target is moved rigidly by the inverse of the sensor's motion (vehicle
odometry), with process noise that grows with time and with the motion. Directions live on the
sphere: u is measured and corrected only in the plane orthogonal to it (2 components) and
renormalised; a measured direction is first flipped to agree with u (d and -d are one axis).
A full update measures p and u; an axis-only update (no end seen) measures only the components
of p and u perpendicular to the measured axis. Gates: the measured point's range from the
camera, position and angle tolerances and a chi-square Mahalanobis gate. A track is valid after
`min_hits` accepted full updates and is reset after `max_misses` frames without any accepted
update (an accepted axis-only update keeps the track alive but is not a hit); a tentative (not
yet valid) track that a measurement fails is re-started from that measurement.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from pipevision.transforms import check_T, frame_from_axis_and_gravity, invert_T, make_T
from pipevision.vision.pose.axis_basis import perpendicular_basis
from pipevision.vision.pose.cylinder import Axis


@dataclass(frozen=True)
class TrackerConfig:
    """Gates, life counters and noise of a pose tracker."""

    min_hits: int = 2  # accepted full updates before the track is valid
    max_misses: int = 5  # consecutive frames without an accepted update before a reset
    range_m: tuple[float, float] = (0.5, 4.0)  # accepted distance of a measurement from the camera
    max_jump_m: float = 0.3  # position tolerance between prediction and measurement [m]
    max_angle_rad: float = 0.26  # direction tolerance (15 deg) [rad]
    gate_prob: float = 0.999  # chi-square gate probability (5 dof full, 4 dof axis-only)
    q_position_m: float = 0.01  # random-walk position noise [m / sqrt(s)]
    q_angle_rad: float = 0.01  # random-walk direction noise [rad / sqrt(s)]
    q_odometry: float = 0.05  # odometry error per unit motion [m/m and rad/rad]
    dt_s: float = 0.1  # frame interval assumed when predict gets none [s]
    floor_sigma_m: float = 1e-3  # added to every position measurement sigma [m]
    floor_sigma_rad: float = 1e-3  # added to every direction measurement sigma [rad]


@dataclass(frozen=True)
class TrackState:
    """A tracker's estimate after a frame."""

    position: np.ndarray | None  # (3,) tracked point [m] (None before the first measurement)
    direction: np.ndarray | None  # (3,) unit axis direction
    cov: np.ndarray | None  # (6, 6) of [position; direction] (rank 5: nothing along direction)
    valid: bool  # at least min_hits accepted full updates since the last reset
    hits: int  # accepted full updates since the last reset
    misses: int  # consecutive frames without an accepted update
    event: str  # what this frame did: init, update, axis, rejected: ..., miss, reset


def camera_motion(
    T_vehicle_prev_vehicle_now: npt.ArrayLike, T_vehicle_cam: npt.ArrayLike
) -> np.ndarray:
    """T_cam_prev_cam_now (4, 4): the camera's motion between frames from the vehicle's."""
    T_vc = check_T(T_vehicle_cam, "T_vehicle_cam")
    return invert_T(T_vc) @ check_T(T_vehicle_prev_vehicle_now, "T_vehicle_prev_vehicle_now") @ T_vc


class _PointAxisFilter:
    """Kalman filter of x = [p (3); u (3)] with the gating and life-counter logic."""

    def __init__(self, cfg: TrackerConfig) -> None:
        self.cfg = cfg
        # on first use: filterpy and scipy.stats cost seconds of a command's start-up
        from filterpy.kalman import KalmanFilter
        from scipy.stats import chi2

        self.kf = KalmanFilter(dim_x=6, dim_z=5)
        self._chi2_full = float(chi2.ppf(cfg.gate_prob, 5))
        self._chi2_axis = float(chi2.ppf(cfg.gate_prob, 4))
        self.reset()

    def reset(self) -> None:
        self.initialized = False
        self.hits = 0
        self.misses = 0

    @property
    def p(self) -> np.ndarray:
        return self.kf.x[:3, 0].copy()

    @property
    def u(self) -> np.ndarray:
        return self.kf.x[3:, 0].copy()

    def predict(self, T_prev_now: np.ndarray | None, dt_s: float | None) -> None:
        if not self.initialized:
            return
        cfg = self.cfg
        dt = cfg.dt_s if dt_s is None else float(dt_s)
        T = np.eye(4) if T_prev_now is None else invert_T(T_prev_now)  # maps prev into now
        R, t = T[:3, :3], T[:3, 3]
        F = np.zeros((6, 6))
        F[:3, :3] = F[3:, 3:] = R
        B = np.vstack([np.eye(3), np.zeros((3, 3))])
        angle = float(np.arccos(np.clip((np.trace(R) - 1) / 2, -1, 1)))
        # The odometry error moves the target by q |t| and turns it by q angle (plus the lever).
        lever = float(np.linalg.norm(self.p))
        var_p = (
            cfg.q_position_m**2 * dt + (cfg.q_odometry * (np.linalg.norm(t) + lever * angle)) ** 2
        )
        var_u = cfg.q_angle_rad**2 * dt + (cfg.q_odometry * angle) ** 2
        u_now = R @ self.u
        Q = np.zeros((6, 6))
        Q[:3, :3] = var_p * np.eye(3)
        Q[3:, 3:] = var_u * (np.eye(3) - np.outer(u_now, u_now))
        self.kf.predict(u=t.reshape(3, 1), B=B, F=F, Q=Q)

    def start(self, p: np.ndarray, u: np.ndarray, cov: np.ndarray) -> None:
        self.kf.x = np.concatenate([p, u / np.linalg.norm(u)]).reshape(6, 1)
        cov = cov + self._floor_cov(u)
        self.kf.P = 0.5 * (cov + cov.T)
        self.initialized = True
        self.hits = 1
        self.misses = 0

    def _floor_cov(self, u: np.ndarray) -> np.ndarray:
        F = np.zeros((6, 6))
        F[:3, :3] = self.cfg.floor_sigma_m**2 * np.eye(3)
        F[3:, 3:] = self.cfg.floor_sigma_rad**2 * (np.eye(3) - np.outer(u, u) / (u @ u))
        return F

    def update_full(self, p_m: np.ndarray, u_m: np.ndarray, cov_m: np.ndarray) -> str:
        """Full update from a point and a direction with their (6, 6) covariance; event string."""
        if not self.initialized:
            self.start(p_m, u_m, cov_m)
            return "init"
        u = self.u
        u_m = u_m if u_m @ u >= 0 else -u_m
        Bu = perpendicular_basis(u)
        H = np.zeros((5, 6))
        H[:3, :3] = np.eye(3)
        H[3:, 3:] = Bu.T
        G = np.zeros((5, 6))  # the measurement [p_m; Bu^T u_m] as a function of [p_m; u_m]
        G[:3, :3] = np.eye(3)
        G[3:, 3:] = Bu.T
        R = G @ (cov_m + self._floor_cov(u_m)) @ G.T
        z = np.concatenate([p_m, Bu.T @ u_m])
        reason = self._gate(p_m, u_m, z, H, R, self._chi2_full)
        if reason:
            if self.hits < self.cfg.min_hits:  # a tentative track: start again from here
                self.start(p_m, u_m, cov_m)
                return f"init (tentative track replaced: {reason})"
            return f"rejected: {reason}"
        self._update(z, H, R)
        self.hits += 1
        self.misses = 0
        return "update"

    def update_axis(self, axis: Axis, R_frame: np.ndarray, t_frame: np.ndarray) -> str:
        """Axis-only update: the tracked point's and direction's components across the axis."""
        if not self.initialized:
            return "rejected: no track to update with an axis only"
        # The axis in the tracker's frame (R_frame, t_frame map `cam` into it).
        d = R_frame @ axis.direction
        d = d if d @ self.u >= 0 else -d
        p_cam = R_frame.T @ (self.p - t_frame)
        foot_cam, _ = axis.point_at(p_cam)
        s = float((p_cam - axis.point) @ axis.direction)
        Rb = np.zeros((6, 6))
        Rb[:3, :3] = Rb[3:, 3:] = R_frame
        A = np.eye(6)
        A[:3, 3:] = s * np.eye(3)  # [foot; d] from [point; direction]
        cov_fd = Rb @ A @ axis.cov @ A.T @ Rb.T + self._floor_cov(d)
        Bd = perpendicular_basis(d)
        G = np.zeros((4, 6))
        G[:2, :3] = Bd.T
        G[2:, 3:] = Bd.T
        R = G @ cov_fd @ G.T
        foot = R_frame @ foot_cam + t_frame
        z = np.concatenate([Bd.T @ foot, np.zeros(2)])
        reason = self._gate(self.p + Bd @ (Bd.T @ (foot - self.p)), d, z, G, R, self._chi2_axis)
        if reason:
            return f"rejected: {reason}"
        self._update(z, G, R)
        self.misses = 0
        return "axis"

    def _gate(
        self,
        p_m: np.ndarray,
        u_m: np.ndarray,
        z: np.ndarray,
        H: np.ndarray,
        R: np.ndarray,
        lim: float,
    ) -> str:
        jump = float(np.linalg.norm(p_m - self.p))
        if jump > self.cfg.max_jump_m:
            return f"position jump {jump:.3g} m > {self.cfg.max_jump_m} m"
        angle = float(np.arccos(np.clip(u_m @ self.u / np.linalg.norm(u_m), -1, 1)))
        if angle > self.cfg.max_angle_rad:
            return f"angle {np.rad2deg(angle):.3g} deg > {np.rad2deg(self.cfg.max_angle_rad):.3g}"
        y = z - H @ self.kf.x[:, 0]
        S = H @ self.kf.P @ H.T + R
        m2 = float(y @ np.linalg.solve(S, y))
        if m2 > lim:
            return f"Mahalanobis^2 {m2:.3g} > {lim:.3g}"
        return ""

    def _update(self, z: np.ndarray, H: np.ndarray, R: np.ndarray) -> None:
        self.kf.update(z.reshape(-1, 1), R=R, H=H)
        u = self.u
        n = float(np.linalg.norm(u))
        self.kf.x[3:, 0] = u / n
        # Project the covariance onto the sphere's tangent plane at the renormalised u.
        J = np.eye(6)
        J[3:, 3:] = (np.eye(3) - np.outer(u, u) / n**2) / n
        P = J @ self.kf.P @ J.T
        self.kf.P = 0.5 * (P + P.T)

    def finish(self, event: str, accepted: bool) -> TrackState:
        """Count a miss when nothing was accepted, reset after too many; the state."""
        if not accepted:
            self.misses += 1
            if self.initialized and self.misses >= self.cfg.max_misses:
                self.reset()
                event = f"{event}; reset after {self.cfg.max_misses} misses"
        if not self.initialized:
            return TrackState(None, None, None, False, self.hits, self.misses, event)
        return TrackState(
            self.p, self.u, self.kf.P.copy(), self.hits >= self.cfg.min_hits, self.hits,
            self.misses, event,
        )  # fmt: skip


def _in_range(p_cam: np.ndarray, cfg: TrackerConfig) -> str:
    r = float(np.linalg.norm(p_cam))
    lo, hi = cfg.range_m
    return "" if lo <= r <= hi else f"range {r:.3g} m outside [{lo}, {hi}] m"


class EndPoseTracker:
    """Tracks the seen end of the pipe in `cam` (MARIS' cTl): end centre and axis direction."""

    def __init__(self, cfg: TrackerConfig | None = None) -> None:
        self.cfg = cfg or TrackerConfig()
        self._f = _PointAxisFilter(self.cfg)

    def step(
        self,
        T_cam_prev_cam_now: npt.ArrayLike | None = None,
        *,
        end: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
        axis: Axis | None = None,
        dt_s: float | None = None,
    ) -> TrackState:
        """Process one frame: predict with the camera motion, then update.

        Args:
            T_cam_prev_cam_now: (4, 4) pose of this frame's camera in the previous one (from
                `camera_motion`); None for no motion.
            end: (p_end (3,) [m], direction into the pipe (3,), cov (6, 6) of [p; direction])
                in `cam`, as `pipe_frame.along_axis(axis, end_point, 0.0)` gives; None when no
                end is seen.
            axis: the axis, used for an axis-only update when `end` is None.
            dt_s: time since the previous frame [s] (default cfg.dt_s).
        """
        f = self._f
        T = (
            None
            if T_cam_prev_cam_now is None
            else check_T(T_cam_prev_cam_now, "T_cam_prev_cam_now")
        )
        f.predict(T, dt_s)
        if end is not None:
            p, u, cov = (np.asarray(a, float) for a in end)
            reason = _in_range(p, self.cfg)
            if reason:
                return f.finish(f"rejected: {reason}", False)
            event = f.update_full(p, u, cov)
            return f.finish(event, not event.startswith("rejected"))
        if axis is not None:
            event = f.update_axis(axis, np.eye(3), np.zeros(3))
            return f.finish(event, event == "axis")
        return f.finish("miss", False)

    def T_cam_end(self, gravity_cam: npt.ArrayLike) -> np.ndarray | None:
        """(4, 4) tracked `end` pose in `cam` (x along the tracked direction), or None."""
        if not self._f.initialized:
            return None
        return make_T(frame_from_axis_and_gravity(self._f.u, gravity_cam), self._f.p)

    def reset(self) -> None:
        """Forget the track."""
        self._f.reset()


class GraspPoseTracker:
    """Tracks the grasp pose in `vehicle` (MARIS' vTg): grasp point and pipe axis direction.

    Args:
        T_vehicle_cam: (4, 4) left camera pose in `vehicle` (system extrinsics).
        T_pipe_grasp: (4, 4) grasp pose in `pipe`; its rotation is applied to the output.
        cfg: gates, counters and noise.
    """

    def __init__(
        self,
        T_vehicle_cam: npt.ArrayLike,
        T_pipe_grasp: npt.ArrayLike | None = None,
        cfg: TrackerConfig | None = None,
    ) -> None:
        self.T_vehicle_cam = check_T(T_vehicle_cam, "T_vehicle_cam").copy()
        self.R_pipe_grasp = (np.eye(4) if T_pipe_grasp is None else np.asarray(T_pipe_grasp))[
            :3, :3
        ]
        self.cfg = cfg or TrackerConfig()
        self._f = _PointAxisFilter(self.cfg)

    def step(
        self,
        T_vehicle_prev_vehicle_now: npt.ArrayLike | None = None,
        *,
        grasp: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
        axis: Axis | None = None,
        dt_s: float | None = None,
    ) -> TrackState:
        """Process one frame; measurements in `cam`, state and output in `vehicle`.

        Args:
            T_vehicle_prev_vehicle_now: (4, 4) vehicle odometry between frames, or None.
            grasp: (p_grasp_cam (3,) [m], direction into the pipe (3,), cov (6, 6)) in `cam`, e.g.
                `pipe_frame.along_axis(axis, end_point, L / 2)` for a grasp at mid-pipe.
            axis: the axis in `cam`, for an axis-only update when `grasp` is None.
            dt_s: time since the previous frame [s].
        """
        f = self._f
        T = None
        if T_vehicle_prev_vehicle_now is not None:
            T = check_T(T_vehicle_prev_vehicle_now, "T_vehicle_prev_vehicle_now")
        f.predict(T, dt_s)
        R, t = self.T_vehicle_cam[:3, :3], self.T_vehicle_cam[:3, 3]
        if grasp is not None:
            p, u, cov = (np.asarray(a, float) for a in grasp)
            reason = _in_range(p, self.cfg)
            if reason:
                return f.finish(f"rejected: {reason}", False)
            Rb = np.zeros((6, 6))
            Rb[:3, :3] = Rb[3:, 3:] = R
            event = f.update_full(R @ p + t, R @ u, Rb @ cov @ Rb.T)
            return f.finish(event, not event.startswith("rejected"))
        if axis is not None:
            event = f.update_axis(axis, R, t)
            return f.finish(event, event == "axis")
        return f.finish("miss", False)

    def T_vehicle_grasp(self, gravity_vehicle: npt.ArrayLike) -> np.ndarray | None:
        """(4, 4) tracked grasp pose in `vehicle`, z from gravity (in `vehicle`), or None."""
        if not self._f.initialized:
            return None
        R = frame_from_axis_and_gravity(self._f.u, gravity_vehicle) @ self.R_pipe_grasp
        return make_T(R, self._f.p)

    def reset(self) -> None:
        """Forget the track."""
        self._f.reset()
