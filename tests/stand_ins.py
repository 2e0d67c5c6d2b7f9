"""Stand-in processors for the I/O tests: a `Processor` whose detections carry a given JSON object.

The applications see only `Processor.process(frame) -> Detection` and `Detection.to_json()`;
a stand-in answers with the object its function builds (the renderer's truth, a fixed miss), so
the tests check what reaches rows, pose bags and messages without running the pipeline.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import numpy as np

from pipevision.vision.detection import Detection
from pipevision.vision.frame import StereoFrame
from pipevision.vision.image.detect2d import Detection2D, Diagnostics, StereoDetection2D
from pipevision.vision.image.roi import RoiResult


@dataclasses.dataclass(frozen=True)
class GivenDetection(Detection):
    """A detection whose `detect --json` object is given whole (nothing else is filled in)."""

    doc: dict[str, Any] = dataclasses.field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        return self.doc


def _nothing_2d() -> StereoDetection2D:
    """Both images' 2D stages as not run: empty ROIs, no lines (what the rerun overlays read)."""
    empty = np.zeros((1, 1), bool)
    roi = RoiResult(band=empty, mask=empty, blobs=(), reason="a stand-in")
    image = Detection2D(None, roi, Diagnostics("roi", "a stand-in", np.ones(3), 0, -1, {}))
    return StereoDetection2D(image, image, 0.0)


def given_detection(frame: StereoFrame, doc: dict[str, Any]) -> Detection:
    """The `GivenDetection` of `frame` with the JSON object `doc`."""
    return GivenDetection(
        frame.stamp_ns, frame.seq, _nothing_2d(), None, None, None, None, None, None, None, {},
        0.0, doc=doc,
    )  # fmt: skip


class StandIn:
    """A `Processor` from a function frame -> `detect --json` object."""

    def __init__(self, fn: Callable[[StereoFrame], dict[str, Any]], cfg: Any = None) -> None:
        self.fn, self.cfg = fn, cfg

    def process(self, frame: StereoFrame) -> Detection:
        return given_detection(frame, self.fn(frame))
