"""`pipevision stream`: run the pipeline on a source and publish every pose as it is found."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pipevision.errors import BagFormatError, PipevisionError, UsageError
from pipevision.io.stream import PosePublisher
from pipevision.vision.frame import FrameSource, Processor, StereoFrame


def is_bag(path: str | Path) -> bool:
    """True for a ROS 1 .bag file or a ROS 2 bag folder (metadata.yaml inside)."""
    p = Path(path)
    return (p.is_file() and p.suffix == ".bag") or (p.is_dir() and (p / "metadata.yaml").is_file())


def open_source(spec: str | Path, **kwargs: Any) -> FrameSource:
    """A FrameSource for "render", a bag, or an image folder.

    Keyword arguments go to RenderSource (n, seed, condition, scale, ...), BagSource (config,
    R_cam_imu, topic names) or ImageFolderSource (period_ns, gravity_cam, q_arm). A bag's
    pairs with a fault are skipped (counted in `StreamStats.faults`; the bag's `faults` list
    says why).

    Raises:
        BagFormatError: the bag cannot be read or holds no stereo pair (it is opened here).
        PipevisionError: `spec` is none of these.
    """
    from pipevision.io.sources import ImageFolderSource, RenderSource

    if str(spec) == "render":
        return RenderSource(**kwargs)
    if is_bag(spec):
        from pipevision.io.bags import BagSource

        return BagSource(spec, **kwargs)
    path = Path(spec)
    if path.suffix == ".bag" and not path.exists():
        raise BagFormatError(f"{path}: bag not found; check the path")
    if path.is_dir() and (any(path.glob("*.db3")) or any(path.glob("*.mcap"))):
        raise BagFormatError(
            f"{path}: a ROS 2 bag folder without metadata.yaml; recreate it with "
            f"`ros2 bag reindex {path}`, then pass the folder again"
        )
    if path.is_dir():
        return ImageFolderSource(spec, **kwargs)
    raise PipevisionError(
        f"source {spec!r}: expected 'render', a .bag file, a ROS 2 bag folder or an image folder"
    )


@dataclass(frozen=True)
class StreamStats:
    """What a stream run did; latencies from frame arrival to publishing [s]."""

    frames: int
    valid: int  # poses with T_cam_pipe
    stale: int  # poses flagged stale
    latency_median_s: float
    latency_p95_s: float
    rate_hz: float  # frames per second over the run
    faults: int = 0  # pairs of a bag skipped for a fault (`pipevision.io.pair_faults`)


def run_stream(
    source: FrameSource,
    process: Processor,
    publisher: PosePublisher,
    *,
    realtime: bool = False,
    max_frames: int | None = None,
    on_result: Callable[[StereoFrame, dict[str, Any]], None] | None = None,
) -> StreamStats:
    """Process frames from `source` and publish each result.

    Args:
        source: the frames.
        process: the pipeline (`detect --json` object per frame).
        publisher: where to publish.
        realtime: pace the frames by their stamps (a recorded bag played back as if live).
        max_frames: stop after this many frames (>= 1; None: the whole source).
        on_result: called with each frame and result (e.g. rerun logging).
    """
    if max_frames is not None and not (isinstance(max_frames, int) and max_frames >= 1):
        raise UsageError(f"--max-frames: expected an integer >= 1 (or none), got {max_frames!r}")
    latencies: list[float] = []
    n_valid = n_stale = 0
    t_start = time.monotonic()
    first_stamp: int | None = None
    for frame in source:
        if realtime:
            first_stamp = frame.stamp_ns if first_stamp is None else first_stamp
            wait = (frame.stamp_ns - first_stamp) * 1e-9 - (time.monotonic() - t_start)
            if wait > 0:
                time.sleep(wait)
        received = time.monotonic_ns()
        result = process(frame)
        msg = publisher.publish(result, frame.stamp_ns, frame.seq, frame.frame_id, received)
        latencies.append((time.monotonic_ns() - received) * 1e-9)
        n_valid += msg["valid"]
        n_stale += msg["stale"]
        if on_result is not None:
            on_result(frame, result)
        if max_frames is not None and len(latencies) >= max_frames:
            break
    elapsed = time.monotonic() - t_start
    lat = np.asarray(latencies) if latencies else np.array([np.nan])
    return StreamStats(
        frames=len(latencies),
        valid=n_valid,
        stale=n_stale,
        latency_median_s=float(np.median(lat)),
        latency_p95_s=float(np.percentile(lat, 95)),
        rate_hz=len(latencies) / elapsed if elapsed > 0 else float("nan"),
        faults=len(getattr(source, "faults", ())),
    )
