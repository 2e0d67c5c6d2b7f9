"""Vehicle navigation: the four Kalman filters of paper section V, with filterpy.

MARIS' vehicle controller ran "two Kalman filters devoted to the estimation of yaw rate and
linear velocities respectively, while other two Kalman filters are employed for the angular
pose and linear position estimation". Here:

- yaw rate: state [r, r'] (constant angular acceleration driven by white noise), gyro r update;
- linear velocity: state [u v w], predicted with the commanded thrust through the model
  M v' = tau - (d_l + d_q |v|) v - omega x (M v) + (W - B) k (diagonal M, k: gravity in body,
  omega from the gyro and the yaw-rate filter), updated by the DVL when it has a sample. With
  no DVL this is open-loop dead reckoning of the commands: it sees neither the thruster dead
  band nor a current, which is what made the pre-DVL trials of paper section VI-C track their
  references badly;
- attitude: state [roll pitch yaw], predicted by integrating the gyro through the Euler-angle
  kinematics, updated by the AHRS (yaw innovation wrapped to (-pi, pi]);
- position: state [x y z] in NED, predicted with R(rpy) v, updated by depth only: in a pool
  with no acoustic positioning x and y are dead-reckoned and their covariance grows.

The angular rates p and q of the estimate are the latest gyro sample, as a vehicle without a
roll/pitch filter would use them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from filterpy.common import Q_discrete_white_noise
from filterpy.kalman import KalmanFilter

from pipevision.sim.plant.sensors import SensorSuiteConfig
from pipevision.vehicle_params import VehicleParams

Vec3 = tuple[float, float, float]


def plant_fields(vehicle: VehicleParams, sensors: SensorSuiteConfig) -> dict[str, Any]:
    """The `NavigationConfig` fields that copy a plant: its vehicle model and sensor noise.

    Their one home is `VehicleParams` and `SensorSuiteConfig`; the filters' defaults are
    `plant_fields(VehicleParams(), SensorSuiteConfig())`.
    """
    M = vehicle.mass_diag
    ahrs = sensors.ahrs.noise_std_rad
    return {
        "mass_diag": (float(M[0]), float(M[1]), float(M[2])),
        "linear_damping": vehicle.linear_damping[:3],
        "quadratic_damping": vehicle.quadratic_damping[:3],
        "net_weight_N": vehicle.net_weight_N,
        "dvl_std_m_s": max(sensors.dvl.noise_std_m_s, 1e-4),
        "gyro_std_rad_s": max(sensors.gyro.noise_std_rad_s, 1e-4),
        "attitude_rate_std_rad_s": max(sensors.gyro.noise_std_rad_s, 1e-4),
        "ahrs_std_rad": (max(ahrs[0], 1e-5), max(ahrs[1], 1e-5), max(ahrs[2], 1e-5)),
        "depth_std_m": max(sensors.depth.noise_std_m, 1e-4),
    }


def _of_default_plant(name: str) -> Any:
    """A dataclass field defaulting to `name` of the default plant's `plant_fields`."""
    return field(default_factory=lambda: plant_fields(VehicleParams(), SensorSuiteConfig())[name])


@dataclass(frozen=True)
class NavigationConfig:
    """Models and noise levels of the four filters (defaults: the default plant's)."""

    mass_diag: Vec3 = _of_default_plant("mass_diag")  # M_RB + M_A, linear DOFs [kg]
    linear_damping: Vec3 = _of_default_plant("linear_damping")  # [N s/m]
    quadratic_damping: Vec3 = _of_default_plant("quadratic_damping")  # [N s^2/m^2]
    net_weight_N: float = _of_default_plant("net_weight_N")  # W - B [N]
    velocity_accel_std_m_s2: float = 0.1  # unmodelled acceleration (process noise)
    dvl_std_m_s: float = _of_default_plant("dvl_std_m_s")  # DVL noise (measurement noise)
    yaw_jerk_var: float = 0.05  # variance of the white angular acceleration rate [rad^2/s^6]
    gyro_std_rad_s: float = _of_default_plant("gyro_std_rad_s")  # gyro noise
    # gyro error driving the attitude prediction
    attitude_rate_std_rad_s: float = _of_default_plant("attitude_rate_std_rad_s")
    ahrs_std_rad: Vec3 = _of_default_plant("ahrs_std_rad")  # AHRS roll, pitch, yaw noise [rad]
    position_velocity_std_m_s: float = 0.02  # velocity error driving the position prediction
    depth_std_m: float = _of_default_plant("depth_std_m")  # depth sensor noise [m]

    @classmethod
    def for_plant(cls, vehicle: VehicleParams, sensors: SensorSuiteConfig) -> NavigationConfig:
        """Filter models and noise levels that match a plant's vehicle and sensors."""
        return cls(**plant_fields(vehicle, sensors))


@dataclass(frozen=True, eq=False)
class NavEstimate:
    """Navigation output at one instant."""

    t_s: float
    p_ned: np.ndarray  # (3,) position [m]
    rpy: np.ndarray  # (3,) roll, pitch, yaw [rad]
    nu: np.ndarray  # (6,) body velocity [u v w p q r]
    velocity_std: np.ndarray  # (3,) 1-sigma of [u v w] [m/s]
    position_std: np.ndarray  # (3,) 1-sigma of [x y z] [m]


def _inv3(S: np.ndarray) -> np.ndarray:
    """Inverse of a (3, 3) matrix by its adjugate (np.linalg.inv costs more on tiny matrices)."""
    (a, b, c), (d, e, f), (g, h, i) = S.tolist()
    A, B, C = e * i - f * h, f * g - d * i, d * h - e * g
    det = a * A + b * B + c * C
    return np.array([[A, c * h - b * i, b * f - c * e],
                     [B, a * i - c * g, c * d - a * f],
                     [C, b * g - a * h, a * e - b * d]]) / det  # fmt: skip


def _kf(dim_x: int, dim_z: int, R: np.ndarray, P0: float) -> KalmanFilter:
    kf = KalmanFilter(dim_x=dim_x, dim_z=dim_z)
    kf.x = np.zeros(dim_x)
    kf.P = np.eye(dim_x) * P0
    kf.R = R
    # filterpy's documented hook for the innovation-covariance inverse
    if dim_z == 1:
        kf.inv = np.reciprocal
    elif dim_z == 3:
        kf.inv = _inv3
    return kf


def euler_rate_matrix(roll: float, pitch: float) -> np.ndarray:
    """(3, 3) T with rpy' = T omega_body (ZYX Euler angles; singular at pitch = +-90 deg)."""
    sr, cr = math.sin(roll), math.cos(roll)
    cp = math.cos(pitch)
    tp = math.tan(pitch)
    return np.array([[1.0, sr * tp, cr * tp], [0.0, cr, -sr], [0.0, sr / cp, cr / cp]])


class Navigation:
    """Yaw-rate, linear-velocity, attitude and position Kalman filters (filterpy)."""

    def __init__(self, config: NavigationConfig | None = None) -> None:
        """Create the filters at the origin, level and at rest; call `reset` to place them."""
        self.config = c = config if config is not None else NavigationConfig()
        self.yaw_rate = _kf(2, 1, np.array([[c.gyro_std_rad_s**2]]), 0.01)
        self.yaw_rate.H = np.array([[1.0, 0.0]])
        self.velocity = _kf(3, 3, np.eye(3) * c.dvl_std_m_s**2, 0.01)
        self.velocity.H = np.eye(3)
        self.attitude = _kf(3, 3, np.diag(np.square(c.ahrs_std_rad)), 0.01)
        self.attitude.H = np.eye(3)
        self.position = _kf(3, 1, np.array([[c.depth_std_m**2]]), 0.01)
        self.position.H = np.array([[0.0, 0.0, 1.0]])
        self._M = np.array(c.mass_diag)
        self._dl = np.array(c.linear_damping)
        self._dq = np.array(c.quadratic_damping)
        self._omega = np.zeros(3)
        self._cache_dt = -1.0
        self._mats: tuple[np.ndarray, ...] = ()
        self.t_s = 0.0

    def reset(
        self, p_ned: np.ndarray, rpy: np.ndarray, nu: np.ndarray | None = None, t_s: float = 0.0
    ) -> None:
        """Initialise the estimate at a known pose (and velocity, default rest)."""
        nu = np.zeros(6) if nu is None else np.asarray(nu, dtype=float)
        self.position.x = np.array(p_ned, dtype=float)
        self.attitude.x = np.array(rpy, dtype=float)
        self.velocity.x = nu[:3].copy()
        self.yaw_rate.x = np.array([nu[5], 0.0])
        self._omega = nu[3:6].copy()
        self.t_s = t_s

    def predict(self, dt: float, tau_cmd_body: np.ndarray) -> None:
        """Propagate all four filters by `dt` [s] with the commanded generalised force (6,)."""
        if dt != self._cache_dt:
            self._set_dt(dt)
        F_yaw, Q_yaw, B_vel, Q_vel, Q_att, Q_pos, eye3 = self._mats
        self.yaw_rate.predict(F=F_yaw, Q=Q_yaw)
        roll, pitch, yaw = self.attitude.x.tolist()
        sr, cr = math.sin(roll), math.cos(roll)
        sp, cp = math.sin(pitch), math.cos(pitch)
        sy, cy = math.sin(yaw), math.cos(yaw)
        # velocity: secant linearisation, F v = v - dt (d_l + d_q |v|) v / M exactly
        v = self.velocity.x
        F = np.diag(1.0 - dt * (self._dl + self._dq * np.abs(v)) / self._M)
        w = self.config.net_weight_N
        t = tau_cmd_body
        # Coriolis of the linear DOFs with diagonal M: -omega x (M v)
        p_, q_, r_ = self._omega[0], self._omega[1], self.yaw_rate.x[0]
        h0, h1, h2 = (self._M * v).tolist()
        u = np.array(
            [
                t[0] - w * sp - (q_ * h2 - r_ * h1),
                t[1] + w * cp * sr - (r_ * h0 - p_ * h2),
                t[2] + w * cp * cr - (p_ * h1 - q_ * h0),
            ]
        )
        self.velocity.predict(u=u, B=B_vel, F=F, Q=Q_vel)
        # attitude: rpy' = T(roll, pitch) omega, omega = [gyro p, gyro q, yaw-rate estimate]
        B_att = dt * euler_rate_matrix(roll, pitch)
        omega = np.array([self._omega[0], self._omega[1], self.yaw_rate.x[0]])
        self.attitude.predict(u=omega, B=B_att, F=eye3, Q=Q_att)
        self.attitude.x[2] = math.remainder(self.attitude.x[2], 2.0 * math.pi)
        # position: p' = R_ned_body v (ZYX Euler angles of the prior attitude)
        B_pos = np.array([
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]) * dt  # fmt: skip
        self.position.predict(u=self.velocity.x, B=B_pos, F=eye3, Q=Q_pos)
        self.t_s += dt

    def _set_dt(self, dt: float) -> None:
        """Cache the matrices that only depend on the prediction step."""
        c = self.config
        eye3 = np.eye(3)
        self._mats = (
            np.array([[1.0, dt], [0.0, 1.0]]),
            Q_discrete_white_noise(2, dt=dt, var=c.yaw_jerk_var),
            np.diag(dt / self._M),
            eye3 * (c.velocity_accel_std_m_s2 * dt) ** 2,
            eye3 * (c.attitude_rate_std_rad_s * dt) ** 2,
            eye3 * (c.position_velocity_std_m_s * dt) ** 2,
            eye3,
        )
        self._cache_dt = dt

    def update_gyro(self, omega_body: np.ndarray) -> None:
        """Use a gyro sample (3,) [rad/s]: r into the yaw-rate filter, p and q as they are."""
        self._omega = np.array(omega_body, dtype=float)
        self.yaw_rate.update(omega_body[2:3])

    def update_dvl(self, v_body: np.ndarray) -> None:
        """Use a DVL sample (3,) [m/s]."""
        self.velocity.update(v_body)

    def update_ahrs(self, rpy: np.ndarray) -> None:
        """Use an AHRS sample (3,) [rad]; the yaw innovation is wrapped to (-pi, pi]."""
        z = np.array(rpy, dtype=float)
        z[2] = self.attitude.x[2] + math.remainder(z[2] - self.attitude.x[2], 2.0 * math.pi)
        self.attitude.update(z)
        self.attitude.x[2] = math.remainder(self.attitude.x[2], 2.0 * math.pi)

    def update_depth(self, z_ned_m: float) -> None:
        """Use a depth sample [m]."""
        self.position.update(np.array([z_ned_m]))

    @property
    def nu(self) -> np.ndarray:
        """(6,) estimated body velocity [u v w p q r]."""
        v = self.velocity.x
        return np.array([v[0], v[1], v[2], self._omega[0], self._omega[1], self.yaw_rate.x[0]])

    @property
    def gravity_body(self) -> np.ndarray:
        """(3,) estimated gravity direction in body (row 2 of R_ned_body)."""
        roll, pitch, _ = self.attitude.x
        cp = math.cos(pitch)
        return np.array([-math.sin(pitch), cp * math.sin(roll), cp * math.cos(roll)])

    def estimate(self) -> NavEstimate:
        """Snapshot of the current estimate."""
        return NavEstimate(
            t_s=self.t_s,
            p_ned=self.position.x.copy(),
            rpy=self.attitude.x.copy(),
            nu=self.nu,
            velocity_std=np.sqrt(np.diag(self.velocity.P)),
            position_std=np.sqrt(np.diag(self.position.P)),
        )
