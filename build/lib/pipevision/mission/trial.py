"""A trial's configuration and its result.

`TrialConfig` fixes everything of one closed-loop grasp trial except the condition: the seed
(start pose, pipe pose, sea current and every noise stream follow from it), the rates, the
image resolution, the timeouts. `TrialResult` is what the campaign writes per trial.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any

from pipevision.errors import ConfigError, check_positive
from pipevision.pipe_spec import PIPE_LENGTH_M, PIPE_RADIUS_M

#: Failure reasons a trial can end with ("" for a success).
FAILURE_REASONS = (
    "not_detected",  # survey timeout: the pipe was never seen
    "target_lost",  # no valid pipe track for too long during the approach
    "grasp_timeout",  # the end-effector did not converge on the grasp pose in time
    "empty_grasp",  # the fingers closed on nothing (current low, motor at the end stop)
    "floor_contact",  # a finger hit the pool floor
    "transport_timeout",  # the arm did not reach the transport posture in time
)


@dataclass(frozen=True)
class ScenarioRanges:
    """Ranges the seeded start pose, pipe pose and current are drawn from (world: NED)."""

    floor_depth_m: float = 4.0  # pool floor (NED z) [m]
    pipe_length_m: float = PIPE_LENGTH_M  # [m]
    pipe_radius_m: float = PIPE_RADIUS_M  # [m]
    clearance_m: float = 0.03  # pipe on supports this far above the floor [m]
    start_distance_m: tuple[float, float] = (3.0, 3.8)  # survey: vehicle centre to pipe [m]
    start_lateral_m: float = 0.3  # survey: sideways offset of the transect, +- [m]
    start_depth_m: tuple[float, float] = (2.5, 2.7)  # vehicle depth at the start [m]
    pipe_cross_rad: float = 0.5  # pipe axis across the heading, +- this [rad]
    over_pipe_error_m: float = 0.1  # hand placement error over the pipe, +- per axis [m]
    over_pipe_yaw_rad: float = 0.2  # hand placement heading error, +- [rad]
    current_max_m_s: float = 0.03  # sea current speed, uniform in [0, this] [m/s]


@dataclass(frozen=True)
class TrialConfig:
    """Everything of one trial but its condition."""

    seed: int = 0  # start pose, pipe pose, current, sensor and vision noise
    scheme: str = "icat"  # control scheme: icat, sequential, no_activations, single_tpik
    image_scale: float = 0.25  # of the full 1292x964 calibration: 0.5 = binned, 0.25 = 323x241
    perception: str = "truth"  # "truth" (renderer truth + noise) or "pipeline"
    vision_rate_hz: float = 10.0  # stereo pairs rendered and processed per second
    arm_period_s: float = 0.02  # TPIK 2 and the mission loop period [s]
    vehicle_period_s: float = 0.1  # TPIK 1 period [s]
    pipe_segments: int = 64  # facets of the rendered pipe (256 at full quality)
    supersample: bool = False  # anti-aliased silhouettes (slower)
    arm_coupling: bool = True  # the arm's reaction on the vehicle (-M_vq qddot)
    gyro_noise_std_rad_s: float = 0.02  # white gyro noise per axis (GyroConfig's default)
    survey_speed_m_s: float = 0.15  # transect speed cap of the survey [m/s]
    vehicle_v_max: tuple[float, ...] = (0.2, 0.2, 0.15, 0.2, 0.2, 0.1)  # TPIK 1 Sat limits
    survey_timeout_s: float = 60.0
    grasp_timeout_s: float = 60.0  # from the first detection to the end of the closure
    close_timeout_s: float = 8.0  # closing the fingers
    lift_m: float = 0.6  # the vehicle rises this much before the arm folds [m]
    lift_timeout_s: float = 15.0  # the lift ends after this even if not fully risen
    transport_timeout_s: float = 30.0
    lost_timeout_s: float = 8.0  # approach aborts after this long without a valid track
    settle_s: float = 1.0  # the grasp pose must hold this long before the fingers close
    close_position_m: float = 0.02  # estimated ee-to-grasp distance that allows closing
    close_angle_rad: float = 0.14  # estimated ee-to-grasp angle that allows closing (8 deg)
    transport_tolerance_rad: float = 0.1  # max joint error to the transport posture
    abort_s: float = 3.0  # time spent in the safe abort before the trial ends
    end_at_grasp: bool = False  # success once the pipe is held (Table I's "successful grasps")
    station_position_m: float = 0.05  # sequential: the vehicle holds its station this close
    station_heading_rad: float = 0.05  # ... and this close in heading, for settle_s
    scenario: ScenarioRanges = field(default_factory=ScenarioRanges)

    def __post_init__(self) -> None:
        """Check rates and resolution."""
        if self.image_scale not in (1.0, 0.5, 0.25, 0.125):
            raise ConfigError(
                f"image_scale must be 1, 0.5, 0.25 or 0.125 of the calibration, "
                f"got {self.image_scale}"
            )
        from pipevision.mission.schemes import check_scheme

        check_scheme(self.scheme)
        if self.perception not in ("truth", "pipeline"):
            raise ConfigError(f"perception must be 'truth' or 'pipeline', got {self.perception!r}")
        if not self.gyro_noise_std_rad_s >= 0:
            raise ConfigError(
                f"TrialConfig.gyro_noise_std_rad_s must be >= 0 [rad/s], "
                f"got {self.gyro_noise_std_rad_s}"
            )
        check_positive("TrialConfig.vision_rate_hz", self.vision_rate_hz, " [Hz]")
        check_positive("TrialConfig.arm_period_s", self.arm_period_s, " [s]")
        k = self.vision_period_s / self.arm_period_s
        if abs(k - round(k)) > 1e-6 or round(k) < 1:
            raise ConfigError(
                f"the vision period 1/{self.vision_rate_hz} s must be a multiple of the arm "
                f"period {self.arm_period_s} s"
            )

    @property
    def vision_period_s(self) -> float:
        """Time between stereo pairs [s]."""
        return 1.0 / self.vision_rate_hz


@dataclass(frozen=True)
class TrialResult:
    """Outcome of one trial (times in simulated seconds from the start, NaN: never)."""

    condition: str
    seed: int
    success: bool
    reason: str  # "" on success, else one of FAILURE_REASONS
    t_detected_s: float  # first detection (survey -> grasp)
    t_close_s: float  # the fingers start closing
    t_grasped_s: float  # the current says the pipe is held
    t_end_s: float  # end of the trial (transport posture reached, or abort done)
    ee_error_m: float  # true ee-to-pipe-axis distance when the fingers started closing
    ee_angle_rad: float  # true angle between ee y and the pipe axis then
    ee_error_final_m: float  # the same distance at the end of the approach or trial
    detection_rate: float  # fraction of processed pairs with a valid measurement
    n_pairs: int  # stereo pairs rendered
    qdot_ref_jitter: float  # RMS of the arm reference's sample-to-sample change [rad/s]
    nu_feedback_jitter: float  # RMS of the angular feedback's sample-to-sample change [rad/s]
    vehicle_speed_error: float  # RMS |true - reference| vehicle linear velocity [m/s]
    wall_s: float  # wall-clock time of the trial [s]
    recording: str = ""  # path of the rerun recording, if one was made
    scheme: str = "icat"  # the control scheme (`pipevision.mission.schemes`)
    transition_step: float = math.nan  # largest |qdot_ref| step at action changes [rad/s]
    joint_limit_s: float = 0.0  # time some joint spent within 0.01 rad of its limit [s]

    def to_row(self) -> dict[str, Any]:
        """A flat dict for a CSV row."""
        return asdict(self)

    def summary(self) -> str:
        """One line: outcome, times and the final error."""
        outcome = "SUCCESS" if self.success else f"FAILED ({self.reason})"
        outcome = f"[{self.scheme}] {outcome}"

        def s(x: float) -> str:
            return "-" if math.isnan(x) else f"{x:.1f} s"

        return (
            f"{outcome}: detected {s(self.t_detected_s)}, closing {s(self.t_close_s)}, "
            f"grasped {s(self.t_grasped_s)}, end {s(self.t_end_s)}; ee-to-axis error at "
            f"closure {self.ee_error_m * 100:.1f} cm, {math.degrees(self.ee_angle_rad):.1f} deg; "
            f"detections {self.detection_rate:.0%} of {self.n_pairs} pairs; "
            f"wall {self.wall_s:.1f} s"
        )
