"""What `pipevision stream sim:ENDPOINT` runs on the plant's frames: their rig and the pipeline.

The rig of the frames a `pipevision sim plant` renders (`sim_rig`, the first frame checked
against it by `check_sim_frame`) and the pipeline as the in-process mission runs it
(`mission_processor`); the frames themselves arrive through
`pipevision.io.stream.frames.SimSource`.
"""

from __future__ import annotations

from pathlib import Path

from pipevision.errors import ConfigError
from pipevision.stereo import StereoRig
from pipevision.vision.frame import StereoFrame
from pipevision.vision.processor import Processor


def sim_rig(scale: float, calib: str | Path | None = None) -> StereoRig:
    """The rig of the frames a `pipevision sim plant --scale SCALE` renders.

    The plant renders with `calib/sim` (or `calib`) at `scale` of its 1292x964 resolution, as
    the in-process mission does (`pipevision.mission.loop._renderer`: scale 1 full resolution,
    below 1 the rig scaled by 2 * scale and binned 2x2), so the same rig is rebuilt here from
    the same two numbers; the frames' size is checked against it (`check_sim_frame`).
    """
    from pipevision.calib_files import load_stereo
    from pipevision.mission.trial import TrialConfig
    from pipevision.sim.render.files import DEFAULT_CALIB

    TrialConfig(image_scale=scale)  # ConfigError for a scale the plant cannot render
    rig = load_stereo(calib if calib is not None else DEFAULT_CALIB)
    return rig if scale == 1.0 else rig.scaled(2.0 * scale).scaled(0.5)


def check_sim_frame(frame: StereoFrame, rig: StereoRig, scale: float) -> None:
    """ConfigError when a plant's frame does not have the size of the rig at `scale`."""
    h, w = frame.left.shape[:2]
    if (w, h) != (rig.left.width, rig.left.height):
        raise ConfigError(
            f"{frame.source}: the plant renders {w}x{h} images, the calibration at --scale "
            f"{scale} is for {rig.left.width}x{rig.left.height}; pass the plant's --scale "
            f"(scale {w / (rig.left.width / scale):.3g})"
        )


def mission_processor(calib_dir: Path, tracking: bool = True) -> Processor:
    """The pipeline as the in-process mission runs it (`PipelinePerception`), for `sim:` sources.

    The edge lines are tracked between frames (unless `tracking` is False) with the camera's
    motion from the frames' `T_world_cam`; there is no end-pose tracker (`track_pose` off): the
    controller's grasp target filters the poses, as in `pipevision demo`.
    """
    from pipevision.vision.line_tracking import LineTrackingConfig
    from pipevision.vision.pipeline import Pipeline, PipelineConfig

    config = PipelineConfig(line_tracking=LineTrackingConfig(enabled=tracking))
    return Pipeline.from_calib(calib_dir, config)
