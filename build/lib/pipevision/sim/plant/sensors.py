"""Vehicle sensors (DVL, AHRS, gyro, depth) with noise, dropouts and on/off switches.

Each sensor is sampled at its own rate by the plant's clock and returns a `Reading`; a disabled
sensor, or a DVL sample lost to a dropout or out of its altitude range, is a `Reading` with
`valid=False` and NaN values, so campaigns can reproduce "no DVL" by switching it off. Noise is
white Gaussian, drawn in blocks from a per-sensor generator (spawned from one seed), so turning a
sensor off does not change the noise of the others. DVL dropouts follow a two-state Markov chain
(Gilbert-Elliott), which gives bursts of lost samples as bottom lock comes and goes.

`LowPassFilter` is the first-order filter MARIS put on its vehicle velocity feedback (cut-off
50 rad/s, paper section VI-D).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from pipevision.errors import ConfigError

Vec3 = tuple[float, float, float]


class LowPassFilter:
    """First-order low-pass y' = wc (x - y), sampled every `dt`: y_k = y_k-1 + a (x_k - y_k-1).

    a = 1 - exp(-wc dt) (step-invariant discretisation), so the discrete response
    |H(w)| = a / |1 - (1 - a) exp(-j w dt)| approaches 1 / sqrt(1 + (w / wc)^2) when w dt << 1.
    """

    def __init__(self, cutoff_rad_s: float, dt: float, y0: np.ndarray | float = 0.0) -> None:
        """Filter with cut-off `cutoff_rad_s` [rad/s] updated every `dt` [s], output `y0`."""
        if cutoff_rad_s <= 0 or dt <= 0:
            raise ConfigError(f"need cutoff_rad_s > 0 and dt > 0, got {cutoff_rad_s}, {dt}")
        self.cutoff_rad_s = float(cutoff_rad_s)
        self.dt = float(dt)
        self.alpha = 1.0 - math.exp(-cutoff_rad_s * dt)
        self.y = np.array(y0, dtype=float)

    def update(self, x: np.ndarray | float) -> np.ndarray:
        """Feed one sample `x`; return the filtered output (same shape as y0)."""
        self.y = self.y + self.alpha * (x - self.y)
        return self.y

    def reset(self, y0: np.ndarray | float = 0.0) -> None:
        """Set the output (and so the state) to `y0`."""
        self.y = np.array(y0, dtype=float)

    def gain(self, omega_rad_s: float) -> float:
        """Magnitude of the discrete filter's frequency response at `omega_rad_s`."""
        a = self.alpha
        return float(a / abs(1.0 - (1.0 - a) * np.exp(-1j * omega_rad_s * self.dt)))

    @staticmethod
    def continuous_gain(omega_rad_s: float, cutoff_rad_s: float) -> float:
        """|H(j w)| = 1 / sqrt(1 + (w / wc)^2) of the continuous first-order filter."""
        return 1.0 / math.sqrt(1.0 + (omega_rad_s / cutoff_rad_s) ** 2)


@dataclass(frozen=True, eq=False)
class Reading:
    """One sensor sample; `value` is NaN when `valid` is False."""

    t_s: float  # sample time [s]
    valid: bool  # False: disabled sensor, dropout or out of range
    value: np.ndarray  # (3,) or (1,) measured quantity, units of the sensor


@dataclass(frozen=True)
class DvlConfig:
    """Doppler velocity log (Teledyne Explorer class) measuring body velocity over ground."""

    enabled: bool = True
    rate_hz: float = 5.0  # ping rate (assumed)
    noise_std_m_s: float = 0.005  # per axis (assumed)
    dropout_start_prob: float = 0.02  # per sample, probability that a dropout burst starts
    dropout_mean_samples: float = 5.0  # mean burst length [samples] (>= 1)
    min_altitude_m: float = 0.3  # no bottom lock closer than this to the floor
    max_altitude_m: float = 80.0  # nor farther than this
    floor_depth_m: float = 4.0  # pool floor depth in NED [m]: altitude = floor - z

    def __post_init__(self) -> None:
        """Check probabilities and ranges."""
        if not 0.0 <= self.dropout_start_prob <= 1.0 or self.dropout_mean_samples < 1.0:
            raise ConfigError("need 0 <= dropout_start_prob <= 1 and dropout_mean_samples >= 1")


@dataclass(frozen=True)
class AhrsConfig:
    """Attitude and heading reference (Microstrain 3DM-GX3 class): roll, pitch, yaw [rad]."""

    enabled: bool = True
    rate_hz: float = 100.0
    noise_std_rad: Vec3 = (0.0035, 0.0035, 0.009)  # 0.2, 0.2, 0.5 deg (assumed)


@dataclass(frozen=True)
class GyroConfig:
    """Body angular rate [p q r] [rad/s]: noisy (vibration included), optional constant bias."""

    enabled: bool = True
    rate_hz: float = 100.0
    noise_std_rad_s: float = 0.02  # per axis (assumed; "particularly noisy" in the paper)
    bias_rad_s: Vec3 = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class DepthConfig:
    """Pressure depth sensor: z in NED [m]."""

    enabled: bool = True
    rate_hz: float = 10.0
    noise_std_m: float = 0.01  # (assumed)


@dataclass(frozen=True)
class SensorSuiteConfig:
    """All four sensors and the seed of their noise."""

    dvl: DvlConfig = field(default_factory=DvlConfig)
    ahrs: AhrsConfig = field(default_factory=AhrsConfig)
    gyro: GyroConfig = field(default_factory=GyroConfig)
    depth: DepthConfig = field(default_factory=DepthConfig)
    seed: int = 0


class _Noise:
    """Standard normal and uniform draws, generated in blocks (numpy calls are costly)."""

    def __init__(self, rng: np.random.Generator, dim: int, block: int = 512) -> None:
        self._rng, self._dim, self._block = rng, dim, block
        self._i = block
        self._n = np.empty((0, dim))
        self._u: list[float] = []

    def normal(self) -> np.ndarray:
        """(dim,) standard normal row."""
        if self._i >= self._block:
            self._n = self._rng.standard_normal((self._block, self._dim))
            self._u = self._rng.random(self._block).tolist()
            self._i = 0
        self._i += 1
        return self._n[self._i - 1]

    def uniform(self) -> float:
        """A uniform draw in [0, 1) (shares the block counter with `normal`)."""
        self.normal()
        return self._u[self._i - 1]


_NAN3 = np.full(3, np.nan)
_NAN1 = np.full(1, np.nan)
_NAN3.setflags(write=False)
_NAN1.setflags(write=False)


class Dvl:
    """DVL: body velocity over ground plus noise, with dropout bursts and an altitude window."""

    def __init__(self, config: DvlConfig, rng: np.random.Generator) -> None:
        """Create the sensor with its own random stream."""
        self.config = config
        self._noise = _Noise(rng, 3)
        self.in_dropout = False

    def sample(self, t_s: float, v_body: np.ndarray, z_ned_m: float) -> Reading:
        """Measure the (3,) body velocity [m/s] at depth `z_ned_m` [m]."""
        c = self.config
        if not c.enabled:
            return Reading(t_s, False, _NAN3)
        if self.in_dropout:
            self.in_dropout = self._noise.uniform() >= 1.0 / c.dropout_mean_samples
        else:
            self.in_dropout = self._noise.uniform() < c.dropout_start_prob
        altitude = c.floor_depth_m - z_ned_m
        if self.in_dropout or not c.min_altitude_m <= altitude <= c.max_altitude_m:
            return Reading(t_s, False, _NAN3)
        return Reading(t_s, True, v_body + c.noise_std_m_s * self._noise.normal())


class Ahrs:
    """AHRS: roll, pitch, yaw plus noise; yaw wrapped to (-pi, pi]."""

    def __init__(self, config: AhrsConfig, rng: np.random.Generator) -> None:
        """Create the sensor with its own random stream."""
        self.config = config
        self._noise = _Noise(rng, 3)
        self._std = np.array(config.noise_std_rad)

    def sample(self, t_s: float, rpy: np.ndarray) -> Reading:
        """Measure the (3,) attitude [rad]."""
        if not self.config.enabled:
            return Reading(t_s, False, _NAN3)
        m = rpy + self._std * self._noise.normal()
        m[2] = math.remainder(m[2], 2.0 * math.pi)
        return Reading(t_s, True, m)


class Gyro:
    """Rate gyro: body angular velocity [p q r] plus bias and noise."""

    def __init__(self, config: GyroConfig, rng: np.random.Generator) -> None:
        """Create the sensor with its own random stream."""
        self.config = config
        self._noise = _Noise(rng, 3)
        self._bias = np.array(config.bias_rad_s)

    def sample(self, t_s: float, omega_body: np.ndarray) -> Reading:
        """Measure the (3,) angular velocity [rad/s]."""
        if not self.config.enabled:
            return Reading(t_s, False, _NAN3)
        noise = self.config.noise_std_rad_s * self._noise.normal()
        return Reading(t_s, True, omega_body + self._bias + noise)


class DepthSensor:
    """Pressure depth sensor: z in NED plus noise."""

    def __init__(self, config: DepthConfig, rng: np.random.Generator) -> None:
        """Create the sensor with its own random stream."""
        self.config = config
        self._noise = _Noise(rng, 1)

    def sample(self, t_s: float, z_ned_m: float) -> Reading:
        """Measure the depth [m] as a (1,) array."""
        if not self.config.enabled:
            return Reading(t_s, False, _NAN1)
        return Reading(t_s, True, z_ned_m + self.config.noise_std_m * self._noise.normal())


class SensorSuite:
    """The four vehicle sensors, each with an independent random stream from one seed."""

    def __init__(self, config: SensorSuiteConfig | None = None) -> None:
        """Create DVL, AHRS, gyro and depth sensor."""
        self.config = config if config is not None else SensorSuiteConfig()
        rngs = [np.random.default_rng(s) for s in np.random.SeedSequence(self.config.seed).spawn(4)]
        self.dvl = Dvl(self.config.dvl, rngs[0])
        self.ahrs = Ahrs(self.config.ahrs, rngs[1])
        self.gyro = Gyro(self.config.gyro, rngs[2])
        self.depth = DepthSensor(self.config.depth, rngs[3])
