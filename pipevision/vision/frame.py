"""One stereo pair with what the pipeline needs beside the images, and the sources that yield it.

`StereoFrame` is the unit every source yields (a bag reader, an image folder, the renderer) and
`Processor` the callable that turns one into the JSON object of `pipevision detect --json`
(DESIGN.md section 2). The I/O edges (`pipevision.io`) only rely on these two.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np

from pipevision.errors import ImageError


@dataclass(frozen=True)
class StereoFrame:
    """A left/right image pair taken at one instant, with the arm's joints and gravity."""

    left: np.ndarray  # (H, W, 3) uint8 BGR, left camera (frame `cam`), unrectified
    right: np.ndarray  # (H, W, 3) uint8 BGR, right camera, unrectified
    stamp_ns: int  # acquisition time of the left image [ns]
    q_arm: np.ndarray | None = None  # (7,) arm joint angles [rad] at stamp_ns, or None
    gravity_cam: np.ndarray | None = None  # (3,) unit gravity direction in `cam`, or None
    seq: int = 0  # index of the pair in its source, from 0
    source: str = ""  # where it came from: a bag path, a folder, "render"
    frame_id: str = "cam"  # the left image's ROS frame_id (poses are reported in it)

    def __post_init__(self) -> None:
        for side in ("left", "right"):
            img = getattr(self, side)
            if not (isinstance(img, np.ndarray) and img.dtype == np.uint8 and img.ndim == 3):
                got = (
                    f"{img.dtype} {img.shape}"
                    if isinstance(img, np.ndarray)
                    else type(img).__name__
                )
                raise ImageError(f"StereoFrame.{side}: expected (H, W, 3) uint8 BGR, got {got}")
        if self.left.shape != self.right.shape:
            raise ImageError(
                f"StereoFrame: left is {self.left.shape} but right is {self.right.shape}; "
                "a stereo pair needs equal image sizes"
            )
        object.__setattr__(self, "stamp_ns", int(self.stamp_ns))
        for name, n in (("q_arm", 7), ("gravity_cam", 3)):
            v = getattr(self, name)
            if v is not None:
                v = np.asarray(v, dtype=float).reshape(-1)
                if v.shape != (n,) or not np.all(np.isfinite(v)):
                    raise ImageError(f"StereoFrame.{name}: expected ({n},) finite, got {v}")
                if name == "gravity_cam" and not np.linalg.norm(v) > 0:
                    raise ImageError(
                        "StereoFrame.gravity_cam: got the zero vector; gravity needs a direction"
                    )
                object.__setattr__(self, name, v)

    @property
    def size(self) -> tuple[int, int]:
        """(width, height) of the images [px]."""
        return int(self.left.shape[1]), int(self.left.shape[0])


@runtime_checkable
class FrameSource(Protocol):
    """Anything that yields stereo frames in time order (bag, image folder, renderer)."""

    def __iter__(self) -> Iterator[StereoFrame]:
        """Yield the frames, oldest first."""
        ...


class Processor(Protocol):
    """The pipeline seen from the I/O edges: one frame in, the `detect --json` object out."""

    def __call__(self, frame: StereoFrame) -> dict[str, Any]:
        """Process one pair: detected, axis_point, axis_dir, end_point, T_cam_pipe, radius, ..."""
        ...


class _Adapter:
    """A pipeline seen as a `Processor`; `last` keeps its raw output (e.g. a Detection)."""

    def __init__(self, fn: Any) -> None:
        self._fn = fn
        self.last: Any = None

    def __call__(self, frame: StereoFrame) -> dict[str, Any]:
        out = self.last = self._fn(frame)
        if not isinstance(out, dict) and hasattr(out, "to_json"):
            out = out.to_json()
        if not isinstance(out, dict):
            raise TypeError(f"the pipeline returned {type(out).__name__}, expected a dict")
        return out


def as_processor(pipeline: Any) -> Processor:
    """The `Processor` of a pipeline object: itself if callable, else its `process` method.

    A result that is not a dict but has `to_json()` (a detection dataclass) is converted, so
    the I/O edges always see the `detect --json` object; the raw result stays in `.last`.
    """
    fn = pipeline if callable(pipeline) else getattr(pipeline, "process", None)
    if fn is None:
        raise TypeError(
            f"expected a callable or an object with process(frame), got {type(pipeline).__name__}"
        )
    return _Adapter(fn)
