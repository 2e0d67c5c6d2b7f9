"""`pipevision detect`: one stereo pair from image files through the pipeline, and its logging."""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pipevision.calib_files import load_stereo
from pipevision.errors import OutputError
from pipevision.io.images import read_bgr
from pipevision.user_files import kernel_filesystem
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
        q_arm: (7,) arm joint angles [rad] (masks the arm), or None (the returned pipeline
            then has no arm model: it masks no later frame either).
        bit_depth: bits actually used by 16-bit images (None: guessed by `read_bgr`).
    """
    # every input is read before the pipeline is built: a wrong file is reported at once, not
    # after a first run's kernel compilation
    load_stereo(calib)
    frame = StereoFrame(
        read_bgr(left, bit_depth=bit_depth),
        read_bgr(right, bit_depth=bit_depth),
        0,
        q_arm=q_arm,
        gravity_cam=gravity_cam,
        source=str(left),
    )
    # without joint angles nothing is masked: the arm's model (Pinocchio, a start-up cost of
    # its own) is loaded only for a pair given them
    pipeline = Pipeline.from_calib(calib, config, robot=None if q_arm is not None else False)
    return DetectRun(pipeline.process(frame), frame, pipeline)


def log_detection(target: str, run: DetectRun) -> str:
    """Log a detection to rerun (FILE.rrd, "web" or a viewer URL); returns where it went.

    Raises:
        OutputError: the recording cannot be written (the detection itself is unaffected).
    """
    from pipevision.io.rerun.log import RerunLogger, detection_overlays

    if target.endswith(".rrd"):
        check_rerun_file(Path(target))
        Path(target).parent.mkdir(parents=True, exist_ok=True)
    try:
        logger = RerunLogger(target, rig=run.pipeline.rig)
        masks, lines = detection_overlays(run.detection, run.frame.left.shape[:2])
        logger.log_frame(run.frame, run.detection.to_json(), masks=masks, lines=lines or None)
        logger.close()
    except OSError as err:
        raise OutputError(f"--rerun {target}: cannot write the recording ({err})") from err
    return logger.url or target


def check_rerun_file(path: Path) -> None:
    """OutputError unless a recording can be written at `path`; creates nothing.

    Called before the work, so that `--rerun /proc/x.rrd` fails at once rather than after it.
    """
    folder = path.parent
    while not folder.exists() and folder != folder.parent:
        folder = folder.parent
    why = None
    if path.is_dir():
        why = "it is a folder"
    elif not folder.is_dir():
        why = f"{folder} is a file, not a folder"
    elif not os.access(folder, os.W_OK) or (path.exists() and not os.access(path, os.W_OK)):
        why = f"{folder} is not writable"
    elif kernel_filesystem(folder):
        why = f"{folder} is a kernel file system, not a place for files"
    if why is not None:
        raise OutputError(
            f"--rerun {path}: cannot write there ({why}); pass a .rrd path in a writable folder"
        )
