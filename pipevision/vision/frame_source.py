"""The contract of every frame source: `FrameSource` (a bag, a folder, the renderer, a plant).

Callers read a source only through these members; every source sets them all when it is built
(`faults` empty and `truths` None where a source has none), so nobody probes for them.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping, Sequence
from typing import Protocol, Self, runtime_checkable

import numpy as np

from pipevision.stereo import StereoRig
from pipevision.vision.frame import StereoFrame


class SkippedPair(Protocol):
    """A pair a source skipped instead of yielding it (a bag's `PairFault`)."""

    @property
    def stamp_ns(self) -> int:
        """The pair's (left image's) stamp [ns]."""
        ...

    @property
    def reason(self) -> str:
        """Why it was skipped."""
        ...


class TruePipe(Protocol):
    """A simulated pipe's true geometry in `cam` (`pipevision.sim.render.truth.PipeTruth`)."""

    @property
    def T_cam_pipe(self) -> np.ndarray:
        """(4, 4) the `pipe` frame in `cam`."""
        ...

    @property
    def axis_point(self) -> np.ndarray:
        """(3,) mid-pipe point on the axis [m]."""
        ...

    @property
    def axis_dir(self) -> np.ndarray:
        """(3,) unit axis direction."""
        ...

    @property
    def radius(self) -> float:
        """[m]."""
        ...

    @property
    def length(self) -> float:
        """[m]."""
        ...


class FrameTruth(Protocol):
    """The truth of one simulated pair (`pipevision.sim.render.truth.Truth`)."""

    @property
    def pipes(self) -> Sequence[TruePipe]:
        """The pipes in the scene."""
        ...


@runtime_checkable
class FrameSource(Protocol):
    """Stereo frames in time order, with the rig they were taken with; close it when done."""

    @property
    def rig(self) -> StereoRig | None:
        """The rig the frames come from when the source knows it (the renderer), else None."""
        ...

    @property
    def faults(self) -> Sequence[SkippedPair]:
        """The pairs skipped in the last pass, and why (empty for sources that skip none)."""
        ...

    @property
    def truths(self) -> Mapping[int, FrameTruth] | None:
        """stamp_ns -> the truth of recent frames (simulated sources), else None."""
        ...

    def __iter__(self) -> Iterator[StereoFrame]:
        """Yield the frames, oldest first."""
        ...

    def close(self) -> None:
        """Release what the source holds open (a file, a socket); closing twice is harmless."""
        ...

    def __enter__(self) -> Self:
        """The source itself."""
        ...

    def __exit__(self, *exc: object) -> None:
        """`close()`."""
        ...
