"""Settings learned from a user's own frames: the pipe's colour model and edge thresholds.

`tune_settings(rig, frames)` finds the pipe in the given stereo frames with the colour-free
detector (`roi.mode` "shape"), or takes it from a box the user draws round it in the left
image, and learns from the pipe's pixels against the rest of the image (the grey-world
restored ROI images the hue band works on):

- the hue band: the shortest circular interval of the hue circle holding `keep` of the pipe's
  saturated pixels (it may wrap through 0, red: `hue_min > hue_max`), and the saturation
  floor half-way between the pipe's and the background's medians;
- the ROI mode: "auto" (the band first, the stereo height where it finds nothing) when that
  band holds most of the pipe and little of the background, else "shape" (a grey, white or
  black pipe has no hue to select, nor a pipe the colour of its floor);
- the edge stage's material test (`edges.min_chroma`): a third of the chromaticity change
  from the pipe to its background, at most the default (an achromatic pipe on a floor of its
  own chromaticity gets none).

It returns the learned `PipelineConfig` with the detection rates on the frames before and
after; it refuses (`NoPipeFound`) when the pipe is found in none of them.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

import cv2
import numpy as np

from pipevision.errors import EXIT_FAILED_RUN, ArgumentError, PipevisionError
from pipevision.stereo import StereoRig
from pipevision.vision.edges.band_search import PredictedLines
from pipevision.vision.edges.profiles import undistortion_table
from pipevision.vision.frame import StereoFrame
from pipevision.vision.image.color import apply_gains
from pipevision.vision.image.detect2d import Detection2D
from pipevision.vision.image.roi_modes import hue_arc
from pipevision.vision.image.shape_roi import predicted_pipe_mask
from pipevision.vision.pipeline import Pipeline, PipelineConfig


class NoPipeFound(PipevisionError):
    """The frames show no pipe the detector (or the box) can learn from."""

    exit_code = EXIT_FAILED_RUN


@dataclass(frozen=True)
class TuneResult:
    """The learned settings and what they change on the frames they were learned from."""

    cfg: PipelineConfig  # the learned settings (write with `dump_pipeline_config`)
    rate_before: float  # fraction of the frames detected with the starting settings
    rate_after: float  # ... with the learned ones
    n_learned: int  # frames the pipe's pixels came from
    pipe_saturation: float  # median saturation (0-255) of the pipe's pixels
    band_recall: float  # fraction of the pipe's pixels in the learned band
    band_false: float  # fraction of the background's pixels in it
    notes: tuple[str, ...]  # what was decided, in words


def detection_rate(pipeline: Pipeline, frames: Sequence[StereoFrame]) -> float:
    """Fraction of `frames` in which `pipeline` finds an axis."""
    if not frames:
        return 0.0
    return sum(pipeline.process(f).axis is not None for f in frames) / len(frames)


def tune_settings(
    rig: StereoRig,
    frames: Sequence[StereoFrame],
    cfg: PipelineConfig | None = None,
    box: tuple[int, int, int, int] | None = None,
    keep: float = 0.95,
    **pipeline_kwargs: object,
) -> TuneResult:
    """Learn the colour model and edge thresholds of the pipe in `frames`.

    Args:
        rig: the full-resolution stereo rig of the frames.
        frames: a few stereo frames with the pipe in view.
        cfg: the starting settings (default `PipelineConfig()`); the learned ones replace
            its ROI band and mode and its edges' `min_chroma`.
        box: (x0, y0, x1, y1) full-resolution pixels of the left image holding the pipe and
            little else (hard cases); None: the colour-free detector finds it.
        keep: fraction of the pipe's saturated pixels the hue band holds.
        pipeline_kwargs: passed to `Pipeline` (e.g. `robot=False`).

    Raises:
        NoPipeFound: the pipe is found in none of the frames (nor given by a box).
    """
    if box is not None:
        _check_box(box, rig.left.size)
    cfg = cfg or PipelineConfig()
    before = Pipeline(rig, cfg, **pipeline_kwargs)  # type: ignore[arg-type]
    rate_before = detection_rate(before, frames)
    finder_cfg = replace(
        cfg, detect2d=replace(cfg.detect2d, roi=replace(cfg.detect2d.roi, mode="shape"))
    )
    finder = Pipeline(rig, finder_cfg, **pipeline_kwargs)  # type: ignore[arg-type]
    det = finder.detector.detectors[0]
    scale = det.roi_camera.width / rig.left.width
    lut = undistortion_table(rig.left, round(scale, 6))
    pipe_px, back_px = [], []
    for frame in frames:
        small = cv2.resize(frame.left, det.roi_camera.size, interpolation=cv2.INTER_AREA)
        if box is None:
            d2 = finder.process(frame)
            left = d2.stereo2d.left
            if d2.axis is None or not left.found:
                continue
            mask = _pipe_mask(left, lut)
            gains = left.diagnostics.gains
        else:
            mask = np.zeros(small.shape[:2], bool)
            x0, y0, x1, y1 = (int(round(c * scale)) for c in box)
            mask[y0:y1, x0:x1] = True
            gains = np.ones(3)
        if mask.sum() < 20:
            continue
        hsv = cv2.cvtColor(apply_gains(small, gains), cv2.COLOR_BGR2HSV_FULL).reshape(-1, 3)
        ring = cv2.dilate(mask.astype(np.uint8), np.ones((15, 15), np.uint8)) > 0
        pipe_px.append(hsv[mask.ravel()])
        back_px.append(hsv[~ring.ravel()])
    if not pipe_px:
        raise NoPipeFound(
            f"no pipe found in the {len(frames)} frames: give frames with the pipe in view, "
            "or --box x0,y0,x1,y1 round it in the left image"
        )
    pipe, back = np.vstack(pipe_px), np.vstack(back_px)
    learned, recall, false, notes = _learn(cfg, pipe, back, keep)
    after = Pipeline(rig, learned, **pipeline_kwargs)  # type: ignore[arg-type]
    return TuneResult(
        learned, rate_before, detection_rate(after, frames), len(pipe_px),
        float(np.median(pipe[:, 1])), recall, false, tuple(notes),
    )  # fmt: skip


def _pipe_mask(d: Detection2D, lut: np.ndarray) -> np.ndarray:
    """(h, w) bool ROI-resolution pixels inside the detected limbs and the detection's ROI."""
    assert d.lines is not None
    lines = d.lines
    ends = np.vstack([lines.upper.endpoints, lines.lower.endpoints])
    pred = PredictedLines(
        (lines.upper.line, lines.lower.line), tuple(t.line for t in lines.terminals), ends, 0.0
    )
    inside = predicted_pipe_mask(pred, lut, inset=0.2)
    # along the pipe: no farther than the limbs' ends (the limb lines run on past them)
    uv = lut.reshape(-1, 2).astype(float)
    axis = ends[1] - ends[0]
    axis /= max(float(np.linalg.norm(axis)), 1e-9)
    s = (uv - ends.mean(axis=0)) @ axis
    s_ends = (ends - ends.mean(axis=0)) @ axis
    along = (s > s_ends.min()) & (s < s_ends.max())
    return inside & along.reshape(inside.shape)


def _learn(
    cfg: PipelineConfig, pipe: np.ndarray, back: np.ndarray, keep: float
) -> tuple[PipelineConfig, float, float, list[str]]:
    """The learned settings from HSV_FULL pipe and background pixels, and the band's scores."""
    notes = []
    s_pipe, s_back = float(np.median(pipe[:, 1])), float(np.median(back[:, 1]))
    sat_min = int(np.clip(0.5 * (s_pipe + s_back), 15, 200))
    sat = pipe[pipe[:, 1] >= sat_min]
    roi = cfg.detect2d.roi
    recall = false = 0.0
    mode = "shape"
    if len(sat) >= 0.3 * len(pipe):
        lo, hi = _hue_interval(sat[:, 0].astype(float), keep)
        roi = replace(roi, hue_scale="full", hue_min=lo, hue_max=hi, sat_min=sat_min)
        recall, false = _in_band(pipe, roi), _in_band(back, roi)
        if recall > 0.5 and false < 0.02:
            mode = "auto"
            notes.append(
                f"hue band {lo:g}-{hi:g} (full scale{', across red' if lo > hi else ''}), "
                f"saturation >= {sat_min}: {recall:.0%} of the pipe, {false:.1%} of the rest"
            )
        else:
            notes.append(
                f"the best hue band holds {recall:.0%} of the pipe and {false:.1%} of the rest: "
                "colour does not separate it, the stereo height does (roi.mode shape)"
            )
    else:
        notes.append(f"the pipe is achromatic (median saturation {s_pipe:.0f}): roi.mode shape")
    # a band that does not separate the pipe is not written (the starting one stays)
    roi = replace(roi if mode == "auto" else cfg.detect2d.roi, mode=mode)
    # the material test: a third of the chromaticity change from the pipe to its background
    chroma = float(np.linalg.norm(_chroma(pipe) - _chroma(back)))
    edges = replace(cfg.detect2d.edges, min_chroma=float(min(cfg.detect2d.edges.min_chroma,
                                                             round(chroma / 3.0, 4))))  # fmt: skip
    notes.append(f"edges.min_chroma {edges.min_chroma:g} (pipe/background chroma {chroma:.3f})")
    d2 = replace(cfg.detect2d, roi=roi, edges=edges)
    return replace(cfg, detect2d=d2), recall, false, notes


def _hue_interval(h: np.ndarray, keep: float) -> tuple[float, float]:
    """(lo, hi) on HSV_FULL of the shortest arc holding `keep` of hues `h`, 2 units wider."""
    lo, hi = hue_arc(h, keep)
    return round((lo - 2.0) % 256, 1), round(min((hi + 2.0) % 256, 255.0), 1)


def _in_band(hsv: np.ndarray, roi: object) -> float:
    """Fraction of (N, 3) HSV_FULL pixels inside a `RoiConfig`'s band."""
    from pipevision.vision.image.roi import band_mask

    img = cv2.cvtColor(hsv.reshape(-1, 1, 3).astype(np.uint8), cv2.COLOR_HSV2BGR_FULL)
    return float(np.mean(band_mask(img, roi) > 0))  # type: ignore[arg-type]


def _chroma(hsv: np.ndarray) -> np.ndarray:
    """(3,) mean chromaticity c / |c| (BGR) of (N, 3) HSV_FULL pixels."""
    bgr = cv2.cvtColor(hsv.reshape(-1, 1, 3).astype(np.uint8), cv2.COLOR_HSV2BGR_FULL)
    c = bgr.reshape(-1, 3).astype(float) + 1.0
    return (c / np.linalg.norm(c, axis=1, keepdims=True)).mean(axis=0)


def _check_box(box: tuple[int, int, int, int], size: tuple[int, int]) -> None:
    """ArgumentError unless the box lies in the image and leaves background round the pipe."""
    (x0, y0, x1, y1), (w, h) = box, size
    if not (0 <= x0 < x1 <= w and 0 <= y0 < y1 <= h):
        raise ArgumentError(f"the box {x0},{y0},{x1},{y1} is not inside the {w}x{h} left images")
    if (x1 - x0) * (y1 - y0) > 0.8 * w * h:
        raise ArgumentError(
            f"the box {x0},{y0},{x1},{y1} covers most of the {w}x{h} image: draw it round the "
            "pipe, so that the background round it can be learnt too"
        )
