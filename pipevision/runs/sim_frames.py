"""What `pipevision stream sim:ENDPOINT` runs on the plant's frames: their rig and the pipeline.

The rig of the frames a `pipevision sim plant` renders (`sim_rig`, checked on the first frame by
`checked_sim_frames`) and the pipeline as the in-process mission runs it (`mission_processor`);
the frames themselves arrive through `pipevision.io.stream.frames.SimSource`.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

from pipevision.errors import ConfigError
from pipevision.vision.frame import Processor, StereoFrame


def sim_rig(scale: float, calib: str | Path | None = None) -> Any:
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


def check_sim_frame(frame: StereoFrame, rig: Any, scale: float) -> None:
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
    motion from the frames' `T_world_cam`; there is no end-pose tracker (`track` off): the
    controller's grasp target filters the poses, as in `pipevision demo`.
    """
    from pipevision.vision.frame import as_processor
    from pipevision.vision.pipeline import Pipeline, PipelineConfig
    from pipevision.vision.tracking import TrackingConfig

    config = PipelineConfig(tracking=TrackingConfig(enabled=tracking))
    process = as_processor(Pipeline.from_calib(calib_dir, config))
    setattr(process, "config", config)  # noqa: B010  (recorded in a recording's manifest)
    return process


def checked_sim_frames(source: Any, rig: Any, scale: float) -> Iterator[StereoFrame]:
    """The source's frames, the first checked against the rig (`check_sim_frame`)."""
    first = True
    for frame in source:
        if first:
            check_sim_frame(frame, rig, scale)
            first = False
        yield frame
