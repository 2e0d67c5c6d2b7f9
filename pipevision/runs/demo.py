"""`pipevision demo`: one trial of the default scenario, a live progress line, a recording."""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TextIO

from pipevision.mission.conditions import DEFAULT_CONDITION
from pipevision.mission.loop import Trial
from pipevision.mission.recording import TrialRecorder
from pipevision.mission.trial import TrialConfig, TrialResult


@dataclass(frozen=True)
class DemoOutput:
    """The demo trial's result and the summary printed for it."""

    result: TrialResult
    summary: str


def run_demo(
    out: str | Path = "out/demo",
    condition: str = DEFAULT_CONDITION,
    seed: int = 0,
    image_scale: float = 0.5,
    perception: str = "pipeline",
    record: bool = True,
    stream: TextIO | None = None,
) -> DemoOutput:
    """Run one trial, print a progress line while it runs; returns its result and summary.

    Args:
        out: folder of the recording (`trial.rrd`).
        condition: a name in `pipevision.mission.conditions.MISSION_CONDITIONS`.
        seed: the trial's seed.
        image_scale: rendered resolution as a fraction of the 1292x964 calibration (0.5: binned).
        perception: "pipeline" (the vision pipeline on rendered pairs) or "truth" (the
            renderer's truth plus noise); the summary names the one that ran.
        record: write the rerun recording.
        stream: where the progress line goes (default stderr).
    """
    stream = stream if stream is not None else sys.stderr
    config = TrialConfig(seed=seed, image_scale=image_scale, perception=perception)
    path = Path(out) / "trial.rrd"
    recorder = TrialRecorder(path) if record else None
    wall0 = time.perf_counter()

    def progress(t: float, phase: str, text: str) -> None:
        line = f"t = {t:5.1f} s  {phase:9s}  {text}  (wall {time.perf_counter() - wall0:5.1f} s)"
        stream.write("\r" + line.ljust(90))
        stream.flush()

    trial = Trial(condition, config, recorder=recorder, progress=progress)
    result = trial.run()
    stream.write("\n")
    w, h = trial.renderer.out_rig.left.width, trial.renderer.out_rig.left.height
    lines = [
        f"condition {condition} (seed {seed}), perception {perception}, images {w}x{h}",
        result.summary(),
    ]
    if record:
        size = recorder.size_summary() if recorder is not None else ""
        lines.append(f"recording: {result.recording}  ({size})")
        lines.append(f"  view it: pipevision view --web {result.recording}")
    return DemoOutput(result, "\n".join(lines))
