"""One stereo pair with what the pipeline needs beside the images: `StereoFrame`.

It is the unit every source yields (a bag reader, an image folder, the renderer, the plant's
stream: `pipevision.vision.frame_source.FrameSource`) and a `Processor` takes
(`pipevision.vision.processor`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipevision.errors import ArgumentError, ImageError

MAX_STAMP_NS = 2**63 - 1  # the wire format's bound (a signed 64-bit time in ns)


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
    T_world_cam: np.ndarray | None = None  # (4, 4) `cam` in a fixed frame (odometry), or None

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
        object.__setattr__(self, "stamp_ns", _stamp(self.stamp_ns))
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
        if self.T_world_cam is not None:
            T = np.asarray(self.T_world_cam, dtype=float)
            if T.shape != (4, 4) or not np.all(np.isfinite(T)):
                raise ImageError(f"StereoFrame.T_world_cam: expected (4, 4) finite, got {T}")
            object.__setattr__(self, "T_world_cam", T)

    @property
    def size(self) -> tuple[int, int]:
        """(width, height) of the images [px]."""
        return int(self.left.shape[1]), int(self.left.shape[0])


def _stamp(value: object) -> int:
    """`value` as a stamp [ns]: a whole number in [0, 2^63 - 1] (ArgumentError otherwise)."""
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise ArgumentError(
            f"StereoFrame.stamp_ns must be a whole number of ns, got the {type(value).__name__} "
            f"{value!r}"
        )
    if not isinstance(value, int | np.integer) and not float(value).is_integer():
        raise ArgumentError(
            f"StereoFrame.stamp_ns must be a whole number of ns, got {value!r}: pass an int "
            "(round(t_s * 1e9))"
        )
    stamp = int(value)
    if not 0 <= stamp <= MAX_STAMP_NS:
        raise ArgumentError(
            f"StereoFrame.stamp_ns must be in [0, 2^63 - 1] ns (as on the wire), got {stamp}"
        )
    return stamp
