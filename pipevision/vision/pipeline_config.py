"""The settings of the vision pipeline: `PipelineConfig` (`pipevision.vision.pipeline` runs it).

Every field is settable from YAML (`pipevision.vision.config_file`); a wrong type or value is a
`ConfigError` where the config is built.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import ClassVar

from pipevision.dataclass_yaml import check_nested_configs
from pipevision.errors import ConfigError, check_non_negative, check_positive
from pipevision.pipe_spec import PIPE_RADIUS_M
from pipevision.vision.image.detect2d import Detect2DConfig
from pipevision.vision.line_tracking import LineTrackingConfig
from pipevision.vision.pose.pipe_frame import PipeFrameConfig
from pipevision.vision.pose.pose_tracking import TrackerConfig

MAX_RADIUS_M = 2.0  # a pipe radius beyond this is in millimetres (or no pipe a gripper takes)


@dataclass(frozen=True)
class PipelineConfig:
    """Settings of the whole pipeline."""

    radius_m: float = PIPE_RADIUS_M  # known pipe radius [m]
    frames: PipeFrameConfig = field(default_factory=PipeFrameConfig)  # length, grasp offset
    detect2d: Detect2DConfig = field(default_factory=Detect2DConfig)
    line_sigma_px: float = 0.3  # a fitted limb line's sigma [px] when not line_sigma_from_fit
    line_sigma_from_fit: bool = True  # each line's noise from its own fit (pose.plane_noise)
    edge_corr_px: float = 2.0  # correlation length of a line's edge samples along it [px]
    line_sigma_floor_px: float = 0.0  # lower bound on a sample's scale beyond quantisation [px]
    edge_bias_factor: float = 1.1  # a line's common offset bias, in its sample scales
    edge_tilt_bias_factor: float = 0.35  # its ends' bias from a tilt, in sample scales
    # the known radius as a nuisance (pose.radius_nuisance): its sigma when the frame has no
    # free-radius fit (one camera, tracked frames), and a floor on the measured one [m]
    radius_model_sigma_m: float = 0.001
    radius_model_floor_m: float = 0.00005
    # each limb's bias terms' scale at least this times the limbs' common bias that the
    # free-radius fit measures (its radius sigma in px at the camera: pose.plane_noise
    # `bias_scale_px`; the lamps' shading); 0: off
    edge_bias_radius_factor: float = 1.0
    # the axis at the radius the limbs' width and radius_m agree on (their inverse-variance
    # pool, pose.radius_nuisance.pooled_radius) when the free-radius fit measured one
    pool_radius: bool = True
    scale_by_chi2: bool = True  # scale the axis covariance by chi2 / dof when above 1 (Birge)
    track_pose: bool = False  # run the end-pose tracker (bags, streams; off for one-shot detect)
    pose_tracker: TrackerConfig = field(default_factory=TrackerConfig)  # its gates and noise
    max_axis_rms_m: float = 0.01  # reject an axis whose planes miss it by more (RMS) [m]
    roll_sigma_deg: float = 0.5  # error of gravity's direction (IMU tilt), the pose's roll [deg]
    end_cluster_m: float = 0.05  # terminal crossings this close belong to the same end [m]
    # ... and when they disagree by more than this many sigma (RMS), the end's variance along
    # the axis is scaled by their chi2 / dof (a terminal on a wrong edge)
    end_consistency_sigma: float = 3.0
    # search each image near the lines predicted from the last frames (sequences)
    line_tracking: LineTrackingConfig = field(default_factory=LineTrackingConfig)
    # flat ports (housing.yaml), both cameras: the radius is estimated about radius_m with this
    # prior sigma [m] (stereo cancels the edges' common inward bias; None: radius_m fixed)
    port_radius_sigma_m: float | None = 0.0005
    # four limbs the axis test rejects (or accepts loosely): one limb, or two, found again
    # within this many px of where the others put it (`limb_repair`) [px]; 0: no repair
    limb_repair_band_px: float = 3.0
    limb_repair_rms_m: float = 0.002  # the kept planes' and the repaired four's RMS, at most

    #: Keys of older settings files, and the key that replaced each (a ConfigError names it).
    RENAMED_KEYS: ClassVar[dict[str, str]] = {
        "track": "track_pose",
        "tracker": "pose_tracker",
        "tracking": "line_tracking",
    }

    def __post_init__(self) -> None:
        """Check the types of the nested settings and the lengths (radius in (0, 2] m)."""
        check_nested_configs(self)
        check_positive("PipelineConfig.radius_m", self.radius_m, " (the pipe radius [m])")
        if self.radius_m > MAX_RADIUS_M:
            raise ConfigError(
                f"PipelineConfig.radius_m {self.radius_m:g} m is beyond any pipe's (> "
                f"{MAX_RADIUS_M:g} m): is radius_m in metres (0.05 for a 100 mm pipe)?"
            )
        check_positive("PipelineConfig.line_sigma_px", self.line_sigma_px)
        check_positive("PipelineConfig.max_axis_rms_m", self.max_axis_rms_m)
        check_non_negative("PipelineConfig.limb_repair_band_px", self.limb_repair_band_px)
        check_positive("PipelineConfig.limb_repair_rms_m", self.limb_repair_rms_m)
        check_positive("PipelineConfig.end_consistency_sigma", self.end_consistency_sigma)
        check_non_negative(
            "PipelineConfig.edge_bias_radius_factor", self.edge_bias_radius_factor, " (0: off)"
        )
        if self.port_radius_sigma_m is not None:
            check_positive("PipelineConfig.port_radius_sigma_m", self.port_radius_sigma_m)
