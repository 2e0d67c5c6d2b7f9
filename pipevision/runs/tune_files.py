"""`pipevision tune`'s job: frames from image files or a bag, settings learned, YAML written."""

from __future__ import annotations

from dataclasses import dataclass
from itertools import islice
from pathlib import Path

from pipevision.errors import ImageError, OutputError
from pipevision.vision.config_file import dump_pipeline_config
from pipevision.vision.frame import StereoFrame
from pipevision.vision.pipeline import Pipeline, PipelineConfig
from pipevision.vision.tuning import TuneResult, tune_settings


@dataclass(frozen=True)
class TuneRun:
    """What `tune_files` learned and where it wrote it."""

    result: TuneResult
    n_frames: int  # frames read
    out: Path  # the settings file written


def read_frames(source: str | Path, size: tuple[int, int], max_frames: int) -> list[StereoFrame]:
    """Up to `max_frames` stereo frames of a folder of image pairs or of a ROS bag.

    A `.bag` file or a folder holding `metadata.yaml` (ROS 2) is a bag; any other folder holds
    `left/` and `right/` images or `left*` / `right*` files (`ImageFolderSource`).
    """
    from pipevision.io.sources import ImageFolderSource

    path = Path(source)
    if not path.exists():
        raise ImageError(f"{path}: no such image folder or bag")
    if path.suffix == ".bag" or (path.is_dir() and (path / "metadata.yaml").exists()):
        from pipevision.io.bags.source import BagSource

        bag = BagSource(path, image_size=size)
        try:
            return list(islice(iter(bag), max_frames))
        finally:
            bag.close()
    return list(islice(iter(ImageFolderSource(path)), max_frames))


def tune_files(
    calib: str | Path,
    source: str | Path,
    out: str | Path,
    config: PipelineConfig | None = None,
    box: tuple[int, int, int, int] | None = None,
    max_frames: int = 10,
) -> TuneRun:
    """Learn the settings of the pipe in a source's first frames and write them to `out`.

    Raises:
        NoPipeFound: the pipe is found in none of the frames (exit code 1).
        OutputError: `out` cannot be written.
    """
    pipeline = Pipeline.from_calib(calib, config)
    rig = pipeline.rig
    frames = read_frames(source, rig.left.size, max_frames)
    if not frames:
        raise ImageError(f"{source}: no stereo frames to learn from")
    kwargs = {"robot": False} if pipeline.detector.masker is None else {}
    result = tune_settings(rig, frames, config, box, **kwargs)
    path = Path(out)
    try:
        path.write_text(dump_pipeline_config(result.cfg))
    except OSError as err:
        raise OutputError(f"{path}: cannot write the settings ({err.strerror})") from err
    return TuneRun(result, len(frames), path)
