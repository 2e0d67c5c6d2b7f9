"""Frame sources besides bags: a folder of image pairs, frames in memory.

A `FrameSource` (`pipevision.vision.frame_source`): iterate it for `StereoFrame`s. The renderer's
source, `RenderSource`, is the simulator's (`pipevision.sim.render.render_source`).
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Iterator, Mapping
from pathlib import Path
from typing import Self

import numpy as np

from pipevision.errors import ImageError
from pipevision.io.images import read_bgr
from pipevision.stereo import StereoRig
from pipevision.vision.frame import StereoFrame
from pipevision.vision.frame_source import FrameTruth, SkippedPair

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".ppm", ".pgm")
_DIGITS = re.compile(r"(\d+)")


def _images(folder: Path) -> list[Path]:
    return sorted(p for p in folder.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)


class ImageFolderSource:
    """Stereo pairs from a folder: `left/` and `right/` subfolders, or `left*`/`right*` files.

    Pairs are matched by sorted order (file names must sort alike on both sides). The stamp of
    pair i is the last number in the left file name when every name has one (e.g. a stamp in
    ns, `left_1700000000123456789.png`), else `i * period_ns`.

    Args:
        folder: the folder.
        period_ns: time between pairs when names carry no stamps [ns].
        gravity_cam: (3,) constant gravity direction in `cam`, or None.
        q_arm: (7,) constant arm joint angles [rad], or None.
        bit_depth: significant bits of 16-bit images (`read_bgr`; None: guessed, with a
            warning).
    """

    def __init__(
        self,
        folder: str | Path,
        period_ns: int = 100_000_000,
        gravity_cam: np.ndarray | None = None,
        q_arm: np.ndarray | None = None,
        bit_depth: int | None = None,
    ) -> None:
        self.folder = Path(folder)
        if self.folder.is_file():
            raise ImageError(
                f"{self.folder} is a file: pass the folder holding the left*/right* images "
                "(`pipevision detect` takes one pair of files)"
            )
        if not self.folder.is_dir():
            raise ImageError(f"{self.folder}: image folder not found")
        if (self.folder / "left").is_dir() and (self.folder / "right").is_dir():
            lefts, rights = _images(self.folder / "left"), _images(self.folder / "right")
        else:
            files = _images(self.folder)
            lefts = [p for p in files if p.name.lower().startswith("left")]
            rights = [p for p in files if p.name.lower().startswith("right")]
        if not lefts or len(lefts) != len(rights):
            raise ImageError(
                f"{self.folder}: found {len(lefts)} left and {len(rights)} right images; expected "
                "equal counts in left/ and right/ subfolders, or files named left*.png / right*.png"
            )
        self.pairs = list(zip(lefts, rights, strict=True))
        nums = [_DIGITS.findall(p.stem) for p, _ in self.pairs]
        if all(nums) and len({int(n[-1]) for n in nums}) == len(nums):
            self.stamps_ns = [int(n[-1]) for n in nums]
        else:
            self.stamps_ns = [i * int(period_ns) for i in range(len(self.pairs))]
        self.gravity_cam, self.q_arm, self.bit_depth = gravity_cam, q_arm, bit_depth
        self.rig: StereoRig | None = None  # the caller's calibration is the folder's
        self.faults: tuple[SkippedPair, ...] = ()  # a pair that does not read raises
        self.truths: Mapping[int, FrameTruth] | None = None

    def close(self) -> None:
        """Nothing is held open between pairs."""

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __len__(self) -> int:
        return len(self.pairs)

    def __iter__(self) -> Iterator[StereoFrame]:
        """Yield the pairs in sorted order."""
        for i, ((lp, rp), t) in enumerate(zip(self.pairs, self.stamps_ns, strict=True)):
            yield StereoFrame(
                left=read_bgr(lp, self.bit_depth),
                right=read_bgr(rp, self.bit_depth),
                stamp_ns=t,
                q_arm=self.q_arm,
                gravity_cam=self.gravity_cam,
                seq=i,
                source=str(self.folder),
            )


class ListSource:
    """Frames already in memory as a `FrameSource` (benchmarks, tests, a replay).

    Args:
        frames: the frames, in time order.
        rig: the rig they were taken with, when known.
    """

    def __init__(self, frames: Iterable[StereoFrame], rig: StereoRig | None = None) -> None:
        self.frames = list(frames)
        self.rig = rig
        self.faults: tuple[SkippedPair, ...] = ()
        self.truths: Mapping[int, FrameTruth] | None = None

    def __len__(self) -> int:
        return len(self.frames)

    def __iter__(self) -> Iterator[StereoFrame]:
        """Yield the frames."""
        return iter(self.frames)

    def close(self) -> None:
        """Nothing is held open."""

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
