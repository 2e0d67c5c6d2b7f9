"""`pipevision detect`: one stereo pair from image files through the pipeline, and its logging."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pipevision.errors import OutputError
from pipevision.io.images import read_bgr
from pipevision.vision.detection import Detection
from pipevision.vision.frame import StereoFrame
from pipevision.vision.pipeline import Pipeline, PipelineConfig


@dataclass(frozen=True)
class DetectRun:
    """A detection with the frame and pipeline that made it (for logging)."""

    detection: Detection
    frame: StereoFrame
    pipeline: Pipeline


def detect_files(
    calib: str | Path,
    left: str | Path,
    right: str | Path,
    config: PipelineConfig | None = None,
    *,
    gravity_cam: np.ndarray | None = None,
    q_arm: np.ndarray | None = None,
    bit_depth: int | None = None,
) -> DetectRun:
    """Detect the pipe in one pair of image files.

    Args:
        calib: calibration folder (left.yaml/right.yaml or camchain.yaml).
        left: the left image file.
        right: the right image file.
        config: pipeline settings (default PipelineConfig()).
        gravity_cam: (3,) gravity direction in `cam` (gives T_cam_pipe), or None.
        q_arm: (7,) arm joint angles [rad] (masks the arm), or None.
        bit_depth: bits actually used by 16-bit images (None: guessed by `read_bgr`).
    """
    pipeline = Pipeline.from_calib(calib, config)
    frame = StereoFrame(
        read_bgr(left, bit_depth=bit_depth),
        read_bgr(right, bit_depth=bit_depth),
        0,
        q_arm=q_arm,
        gravity_cam=gravity_cam,
        source=str(left),
    )
    return DetectRun(pipeline.process(frame), frame, pipeline)


def log_detection(target: str, run: DetectRun) -> str:
    """Log a detection to rerun (FILE.rrd, "web" or a viewer URL); returns where it went.

    Raises:
        OutputError: the recording cannot be written (the detection itself is unaffected).
    """
    from pipevision.io.rerun.log import RerunLogger, detection_overlays

    if target.endswith(".rrd"):
        _check_writable(Path(target))
    try:
        logger = RerunLogger(target, rig=run.pipeline.rig)
        masks, lines = detection_overlays(run.detection, run.frame.left.shape[:2])
        logger.log_frame(run.frame, run.detection.to_json(), masks=masks, lines=lines or None)
        logger.close()
    except OSError as err:
        raise OutputError(f"--rerun {target}: cannot write the recording ({err})") from err
    return logger.url or target


def _check_writable(path: Path) -> None:
    """OutputError unless `path` can be created (its folder made, a file opened in it)."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with path.open("ab"):
            pass
    except OSError as err:
        raise OutputError(
            f"--rerun {path}: cannot write there ({err.strerror or err}); "
            "pass a .rrd path in a writable folder"
        ) from err
