"""The contract of a pipeline seen from the applications: `Processor`, frame in, `Detection` out.

`pipevision.vision.pipeline.Pipeline` is one; a factory of one's own (`--processor
MODULE:FUNCTION`) returns another. The applications turn the `Detection` into JSON only where
it leaves the process (`Detection.to_json()`: rows, pose messages).
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

from pipevision.vision.detection import Detection
from pipevision.vision.frame import StereoFrame
from pipevision.vision.pipeline import PipelineConfig


@runtime_checkable
class Processor(Protocol):
    """Turns stereo frames into detections, one at a time (it may keep state between them)."""

    @property
    def cfg(self) -> PipelineConfig | None:
        """The pipeline's settings (recorded in the manifests); None: a processor of one's own."""
        ...

    def process(self, frame: StereoFrame) -> Detection:
        """The detection of one stereo frame."""
        ...
