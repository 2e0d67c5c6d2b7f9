"""A short recording of rendered pairs (truth as the result, masks, lines) for viewer tests."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pipevision.io.rerun.draw import Undistorter, axis_lines
from pipevision.io.rerun.log import RerunLogger


@dataclass(frozen=True)
class ShortRecording:
    """What was logged: the file, the rig, and the last pair's logged left image and masks."""

    path: Path
    rig: Any
    left_rgb: np.ndarray  # (H, W, 3) the last left image as logged (undistorted), RGB
    left_masks: np.ndarray  # (H, W) bool, any mask of the last left image (undistorted)


def write_short_recording(path: Path, n: int = 5, seed: int = 5) -> ShortRecording:
    """Render `n` pairs (RenderSource, 323x241) and log them with their truth as the result."""
    from pipevision.sim.render.render_source import RenderSource
    from pipevision.vision.pose.true_lines import true_limb_lines

    src = RenderSource(n=n, seed=seed, arm="reach")
    log = RerunLogger(path, rig=src.rig)
    for f in src:
        t = src.truths[f.stamp_ns]
        p = t.pipes[0]
        result = {
            "detected": True,
            "axis_point": p.axis_point,
            "axis_dir": p.axis_dir,
            "T_cam_pipe": p.T_cam_pipe,
            "radius": p.radius,
        }
        masks = {
            "left/roi": t.left.pipe_mask(0),
            "left/arm": t.left.arm_mask,
            "right/roi": t.right.pipe_mask(0),
            "right/arm": t.right.arm_mask,
        }
        lines = axis_lines(p.axis_point, p.axis_dir, src.rig)  # orange
        lines["left/fitted"] = true_limb_lines(src.rig.left.K, p.axis_point, p.axis_dir, p.radius)
        log.log_frame(f, result, truth=t, masks=masks, lines=lines)
        last, last_masks = f, masks
    log.close()
    und = Undistorter(src.rig.left)
    any_mask = (last_masks["left/roi"] | last_masks["left/arm"]).astype(np.uint8)
    return ShortRecording(
        path,
        src.rig,
        und.image(last.left)[:, :, ::-1].copy(),
        und.labels(any_mask).astype(bool),
    )
