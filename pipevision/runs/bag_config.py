"""What process-bag does besides running the pipeline: `ProcessBagConfig`."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from pipevision.io.bags.source import BagConfig


@dataclass(frozen=True)
class ProcessBagConfig:
    """What process-bag does besides running the pipeline."""

    out_dir: Path  # output folder (created)
    calib: Path | None = None  # calibration folder; None: from the bag's camera_info
    results_format: str = "jsonl"  # "jsonl" or "csv"
    resume: bool = True  # keep earlier rows and skip their pairs (False: start afresh)
    bag: BagConfig = field(default_factory=BagConfig)  # stamp tolerance, signal windows
    imu_frame: str = "vehicle"  # axes of the IMU: "cam", "vehicle" (FRD), "vehicle_flu"
    topics: tuple[tuple[str, str], ...] = ()  # explicit topics: (("left", "/cam/l/img"), ...)
    save_overlays: str | None = None  # misses, all or every:N: OUT/<name>.overlays/<seq>.png
    rerun: str | None = None  # --rerun TARGET: FILE.rrd ({bag}: the bag's name), web, a URL
