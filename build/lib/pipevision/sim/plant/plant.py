"""The simulated UVMS plant: what the kinematic controller drives.

One object composes the Fossen vehicle, the eight thrusters with priority allocation, the vehicle
DCL, the arm joint loops, the gripper, the sensors and the navigation filters, and steps them on
a multi-rate clock (paper sections III-B9, III-C, III-D, V):

    every base step (default 100 Hz):  thruster lag, vehicle dynamics (RK4)
    gyro and AHRS (100 Hz), depth (10 Hz), DVL (5 Hz):  sample the true state
    vehicle loop (50 Hz):  navigation filters, DCL (PI + feedforward), thrust allocation
    arm loop (100 Hz):  joint PI velocity loops, gripper

Inputs are the kinematic references (vehicle body velocity, arm joint velocities) held over each
`step`; outputs are the true state and the measurements, including `nu_feedback`, the vehicle
velocity the arm compensation of III-B9 should use: navigation velocity plus gyro rates, through
the 50 rad/s first-order filter unless it is switched off (paper section VI-D).

The arm's reaction on the vehicle is ignored by default. `set_arm_coupling(M_vq)` models it as
a disturbance wrench -M_vq qddot on the vehicle (the linearised inertial coupling block of the
floating-base mass matrix, which the caller computes from the robot model); any other external
wrench can be passed to `step`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from pipevision.control.allocation import DEFAULT_LEVELS, PriorityAllocator
from pipevision.control.dcl import VehicleDCL, VehicleDCLConfig, thrust_limits
from pipevision.errors import ConfigError
from pipevision.sim.plant.arm_plant import (
    ArmLimits,
    ArmPlant,
    ArmPlantConfig,
    Gripper,
    GripperConfig,
)
from pipevision.sim.plant.clock import MultiRateClock, period_steps
from pipevision.sim.plant.navigation import NavEstimate, Navigation, NavigationConfig
from pipevision.sim.plant.sensors import LowPassFilter, Reading, SensorSuite, SensorSuiteConfig
from pipevision.sim.plant.thrusters import Thrusters
from pipevision.sim.plant.vehicle import VehicleModel, VehicleState
from pipevision.vehicle_params import ThrusterParams, VehicleParams


@dataclass(frozen=True)
class PlantConfig:
    """Rates and sub-configurations of the plant (defaults: the MARIS-like set-up)."""

    base_rate_hz: float = 100.0  # physics step
    vehicle_rate_hz: float = 50.0  # navigation + vehicle DCL + allocation
    arm_rate_hz: float = 100.0  # arm joint loops + gripper
    vehicle: VehicleParams = field(default_factory=VehicleParams)
    thrusters: ThrusterParams = field(default_factory=ThrusterParams)
    dcl: VehicleDCLConfig | None = None  # None: for_vehicle(vehicle), tau_max from thrusters
    allocation_levels: tuple[tuple[int, ...], ...] = DEFAULT_LEVELS  # N; X, Y; Z
    arm: ArmPlantConfig = field(default_factory=ArmPlantConfig)
    gripper: GripperConfig = field(default_factory=GripperConfig)
    sensors: SensorSuiteConfig = field(default_factory=SensorSuiteConfig)
    navigation: NavigationConfig | None = None  # None: NavigationConfig.for_plant(...)
    dcl_feedback: str = "nav"  # vehicle DCL feedback: "nav" estimates or "truth"
    feedback_filter: bool = True  # first-order filter on nu_feedback (paper VI-D)
    feedback_cutoff_rad_s: float = 50.0
    integrator: str = "rk4"  # vehicle integrator: "rk4", "heun" or "euler"

    def __post_init__(self) -> None:
        """Check the choices that are strings."""
        if self.dcl_feedback not in ("nav", "truth"):
            raise ConfigError(f"dcl_feedback must be 'nav' or 'truth', got {self.dcl_feedback!r}")


@dataclass(frozen=True, eq=False)
class PlantTruth:
    """True state of the plant at one instant."""

    vehicle: VehicleState  # pose in NED, body velocity
    q: np.ndarray  # (n,) joint positions [rad]
    qdot: np.ndarray  # (n,) joint velocities [rad/s]
    thrust_N: np.ndarray  # (8,) produced thrust
    tau_body: np.ndarray  # (6,) thrust wrench on the vehicle [N, N m]
    gripper_angle_rad: float
    gripper_in_contact: bool


@dataclass(frozen=True, eq=False)
class PlantMeasurements:
    """What the controller can know at one instant."""

    t_s: float
    nu_feedback: np.ndarray  # (6,) vehicle velocity feedback for the arm compensation
    nav: NavEstimate  # navigation filters' estimate
    dvl: Reading  # latest samples (valid=False: disabled, dropout, none yet)
    ahrs: Reading
    gyro: Reading
    depth: Reading
    q: np.ndarray  # (n,) joint encoder positions [rad]
    qdot: np.ndarray  # (n,) joint velocities [rad/s]
    gripper_current_A: float


class Plant:
    """Vehicle + thrusters + allocation + DCL + arm + gripper + sensors + navigation."""

    def __init__(
        self,
        config: PlantConfig | None = None,
        arm_limits: ArmLimits | None = None,
        q0: np.ndarray | None = None,
    ) -> None:
        """Build the plant at rest at the NED origin; `arm_limits` default: the robot model's."""
        self.config = c = config if config is not None else PlantConfig()
        self.dt = 1.0 / c.base_rate_hz
        k_v = period_steps(c.vehicle_rate_hz, c.base_rate_hz, "vehicle loop")
        k_a = period_steps(c.arm_rate_hz, c.base_rate_hz, "arm loop")
        self.vehicle = VehicleModel(c.vehicle, c.integrator)
        self.thrusters = Thrusters(c.thrusters)
        tp = c.thrusters
        self.allocator = PriorityAllocator(
            self.thrusters.B, tp.f_min, tp.f_max, c.allocation_levels
        )
        tau_max = thrust_limits(tp, c.allocation_levels)
        self.dcl = VehicleDCL(
            c.dcl if c.dcl is not None else VehicleDCLConfig.for_vehicle(c.vehicle, tau_max=tau_max)
        )
        limits = arm_limits if arm_limits is not None else ArmLimits.load()
        self.arm = ArmPlant(limits, c.arm, q0)
        self.gripper = Gripper(c.gripper, seed=c.sensors.seed + 1)
        self.sensors = SensorSuite(c.sensors)
        nav_cfg = c.navigation or NavigationConfig.for_plant(c.vehicle, c.sensors)
        self.navigation = Navigation(nav_cfg)
        n = limits.n
        self.nu_ref = np.zeros(6)
        self.qdot_ref = np.zeros(n)
        self.wrench_ext_body = [0.0] * 6
        self._coupling: np.ndarray | None = None
        self._reaction = np.zeros(6)
        self._tau_cmd = np.zeros(6)
        self._dt_v, self._dt_a = k_v * self.dt, k_a * self.dt
        self.clock = MultiRateClock(self.dt)
        sc = c.sensors
        for name, rate, enabled, fn in (
            ("gyro", sc.gyro.rate_hz, sc.gyro.enabled, self._sample_gyro),
            ("ahrs", sc.ahrs.rate_hz, sc.ahrs.enabled, self._sample_ahrs),
            ("depth", sc.depth.rate_hz, sc.depth.enabled, self._sample_depth),
            ("dvl", sc.dvl.rate_hz, sc.dvl.enabled, self._sample_dvl),
        ):
            if enabled:
                self.clock.add_task(name, period_steps(rate, c.base_rate_hz, name), fn)
        self.clock.add_task("vehicle", k_v, self._vehicle_loop)
        self.clock.add_task("arm", k_a, self._arm_loop, offset=k_a - 1)
        # the feedback filter runs at the gyro rate, or at the vehicle rate with no gyro
        dt_fb = (
            period_steps(sc.gyro.rate_hz, c.base_rate_hz, "gyro") * self.dt
            if sc.gyro.enabled
            else self._dt_v
        )
        self._fb_filter = LowPassFilter(c.feedback_cutoff_rad_s, dt_fb, np.zeros(6))
        self.reset()

    # ----------------------------------------------------------------- set-up
    def reset(
        self,
        p_ned: np.ndarray | tuple[float, float, float] = (0.0, 0.0, 2.0),
        rpy: np.ndarray | tuple[float, float, float] = (0.0, 0.0, 0.0),
        q0: np.ndarray | None = None,
    ) -> None:
        """Put the vehicle at rest at `p_ned` [m], `rpy` [rad], the arm at `q0`; time 0.

        Controllers, filters and the gripper start afresh; the noise streams are not reseeded
        (build a new Plant with another `SensorSuiteConfig.seed` for another trial).
        """
        self.vehicle.reset(p_ned, rpy)
        self.thrusters.reset()
        self.dcl.reset()
        self.arm.reset(q0 if q0 is not None else self.arm.q)
        self.navigation.reset(np.asarray(p_ned, dtype=float), np.asarray(rpy, dtype=float))
        self.gripper.reset()
        self.clock.reset()
        self._tau_cmd = np.zeros(6)
        self._reaction = np.zeros(6)
        self._fb_filter.reset(np.zeros(6))
        self.nu_feedback = np.zeros(6)
        self._fb_raw = np.zeros(6)
        nan3 = Reading(0.0, False, np.full(3, np.nan))
        self.last_dvl, self.last_ahrs, self.last_gyro = nan3, nan3, nan3
        self.last_depth = Reading(0.0, False, np.full(1, np.nan))
        self._fresh: set[str] = set()

    def set_arm_coupling(self, M_vq: np.ndarray | None) -> None:
        """Model the arm's reaction as tau = -M_vq qddot on the vehicle; None switches it off.

        Args:
            M_vq: (6, n) vehicle-joint block of the floating-base mass matrix [kg m, kg m^2],
                body frame at the vehicle CG, rows [X Y Z K M N].
        """
        if M_vq is None:
            self._coupling = None
            self._reaction = np.zeros(6)
            return
        M = np.asarray(M_vq, dtype=float)
        if M.shape != (6, self.arm.limits.n):
            raise ConfigError(f"M_vq must be (6, {self.arm.limits.n}), got {M.shape}")
        self._coupling = M

    # ----------------------------------------------------------------- stepping
    @property
    def t_s(self) -> float:
        """Simulated time [s]."""
        return self.clock.t

    def step(
        self,
        nu_ref: np.ndarray,
        qdot_ref: np.ndarray,
        dt: float | None = None,
        wrench_ext_body: np.ndarray | None = None,
    ) -> None:
        """Advance by `dt` [s] (a multiple of the base step; default one) holding the references.

        Args:
            nu_ref: (6,) vehicle velocity reference in body frame [u v w p q r] (p, q ignored:
                roll and pitch are passive).
            qdot_ref: (n,) arm joint velocity references [rad/s].
            dt: time to advance [s], an integer number of base steps.
            wrench_ext_body: (6,) extra wrench on the vehicle [N, N m], held over `dt`.
        """
        n = 1 if dt is None else round(dt / self.dt)
        if n < 1 or (dt is not None and abs(n * self.dt - dt) > 1e-9):
            raise ConfigError(
                f"dt must be a positive multiple of the base step {self.dt} s, got {dt}"
            )
        self.nu_ref = np.asarray(nu_ref, dtype=float)
        self.qdot_ref = np.asarray(qdot_ref, dtype=float)
        if wrench_ext_body is None:
            self.wrench_ext_body = [0.0] * 6
        else:
            self.wrench_ext_body = [float(v) for v in wrench_ext_body]
        tick, thr, veh, dtb = self.clock.tick, self.thrusters, self.vehicle, self.dt
        B, ext = self.thrusters.B, self.wrench_ext_body
        for _ in range(n):
            tick()
            tau = (B @ thr.step(dtb) + self._reaction).tolist()
            veh.step([a + b for a, b in zip(tau, ext, strict=True)], dtb)

    # ----------------------------------------------------------------- loops (clock tasks)
    def _sample_gyro(self) -> None:
        nu = self.vehicle.x_view
        r = self.sensors.gyro.sample(self.t_s, np.array(nu[10:13]))
        self.last_gyro = r
        self._fresh.add("gyro")
        self._fb_raw[3:] = r.value
        self._update_feedback()

    def _sample_ahrs(self) -> None:
        self.last_ahrs = self.sensors.ahrs.sample(self.t_s, self.vehicle.rpy)
        self._fresh.add("ahrs")

    def _sample_depth(self) -> None:
        self.last_depth = self.sensors.depth.sample(self.t_s, self.vehicle.x_view[2])
        self._fresh.add("depth")

    def _sample_dvl(self) -> None:
        x = self.vehicle.x_view
        self.last_dvl = self.sensors.dvl.sample(self.t_s, np.array(x[7:10]), x[2])
        self._fresh.add("dvl")

    def _update_feedback(self) -> None:
        if self.config.dcl_feedback == "truth":
            fb = self.vehicle.nu
        else:
            fb = self._fb_raw
        self.nu_feedback = self._fb_filter.update(fb) if self.config.feedback_filter else fb.copy()

    def _vehicle_loop(self) -> None:
        nav, fresh = self.navigation, self._fresh
        nav.predict(self._dt_v, self._tau_cmd)
        if "gyro" in fresh and self.last_gyro.valid:
            nav.update_gyro(self.last_gyro.value)
        if "ahrs" in fresh and self.last_ahrs.valid:
            nav.update_ahrs(self.last_ahrs.value)
        if "depth" in fresh and self.last_depth.valid:
            nav.update_depth(float(self.last_depth.value[0]))
        if "dvl" in fresh and self.last_dvl.valid:
            nav.update_dvl(self.last_dvl.value)
        fresh.clear()
        self._fb_raw[:3] = nav.velocity.x
        if not self.config.sensors.gyro.enabled:
            self._fb_raw[3:] = nav.nu[3:]
            self._update_feedback()
        if self.config.dcl_feedback == "truth":
            nu_meas, k = self.vehicle.nu, self.vehicle.R_ned_body[2]
        else:
            nu_meas, k = nav.nu, nav.gravity_body
        tau = self.dcl.update(self.nu_ref, nu_meas, self._dt_v, k)
        f = self.allocator.allocate(tau)
        self.thrusters.command(f)
        self._tau_cmd = self.allocator.achieved(f)

    def _arm_loop(self) -> None:
        self.arm.step(self.qdot_ref, self._dt_a)
        self.gripper.step(self._dt_a)
        if self._coupling is not None:
            self._reaction = -(self._coupling @ self.arm.qddot)

    # ----------------------------------------------------------------- outputs
    def truth(self) -> PlantTruth:
        """Snapshot of the true state."""
        return PlantTruth(
            vehicle=self.vehicle.state(),
            q=self.arm.q.copy(),
            qdot=self.arm.qdot.copy(),
            thrust_N=self.thrusters.thrust_N.copy(),
            tau_body=self.thrusters.wrench_body(),
            gripper_angle_rad=self.gripper.angle_rad,
            gripper_in_contact=self.gripper.in_contact,
        )

    def measurements(self) -> PlantMeasurements:
        """Snapshot of what the controller can measure."""
        return PlantMeasurements(
            t_s=self.t_s,
            nu_feedback=self.nu_feedback.copy(),
            nav=self.navigation.estimate(),
            dvl=self.last_dvl,
            ahrs=self.last_ahrs,
            gyro=self.last_gyro,
            depth=self.last_depth,
            q=self.arm.q.copy(),
            qdot=self.arm.qdot.copy(),
            gripper_current_A=self.gripper.current_A,
        )
