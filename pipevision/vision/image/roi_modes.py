"""The ROI modes (`RoiConfig.mode`): which region each image's edge search starts from.

- "colour": the hue band (`roi.find_roi`), MARIS' fast path;
- "shape": the stereo height ROI (`shape_roi.ShapeRoiFinder`), any colour;
- "auto" (default): the hue band, then, in an image where it gave no limb pair, the stereo
  height ROI of the pair.

A tracked image (`PipeDetector2D.track`) keeps the kind of ROI its lines were detected in:
the hue band in the band box after a colour detection (as before: a pipe that leaves the
view leaves the band empty, and the track ends), the predicted pipe itself
(`shape_roi.predicted_pipe_mask`) with the colour-free edge test after a stereo height one
(the pair's axis test then ends a track the edges no longer support).
"""

from __future__ import annotations

from dataclasses import replace
from typing import TYPE_CHECKING

import cv2
import numpy as np

from pipevision.vision.edges.band_search import PredictedLines
from pipevision.vision.image.roi import RoiConfig, RoiResult, band_mask, find_roi
from pipevision.vision.image.shape_roi import ShapeRoi, ShapeRoiConfig, predicted_pipe_mask

if TYPE_CHECKING:
    from pipevision.vision.image.detect2d import Detection2D, PipeDetector2D


def roi_box_has(mask: np.ndarray | None) -> bool:
    """True when a (cropped) bool mask has a set pixel."""
    return mask is not None and bool(cv2.countNonZero(mask.view(np.uint8)))


def hue_arc(hue_full: np.ndarray, keep: float) -> tuple[float, float]:
    """(lo, hi) on HSV_FULL of the shortest circular arc holding `keep` of the hues (0-255).

    `lo > hi` when the arc wraps through 0 (red), as `RoiConfig` takes it.
    """
    hist = np.bincount(np.clip(hue_full.astype(int), 0, 255), minlength=256).astype(float)
    csum = np.concatenate([[0.0], np.cumsum(np.concatenate([hist, hist]))])
    ends = np.searchsorted(csum, csum[:256] + keep * hist.sum())
    start = int(np.argmin(ends - np.arange(256)))
    return float(start), float(min(ends[start], start + 255) % 256)


def learned_band(restored: np.ndarray, band: np.ndarray, cfg: ShapeRoiConfig) -> np.ndarray | None:
    """The pixels near a stereo height ROI in its own pixels' hue band, or None (achromatic).

    Args:
        restored: (h, w, 3) uint8 colour-restored ROI-resolution image.
        band: (h, w) uint8 0/255 stereo height ROI of that image.
        cfg: `learn_min_sat`, `learn_keep`, `learn_reach_px`.

    Returns:
        (h, w) uint8 0/255, or None when the ROI's pixels are not saturated enough to have a
        hue (a grey, white or black pipe), or the band holds too few of them.
    """
    if cfg.learn_min_sat <= 0 or cv2.countNonZero(band) < 20:
        return None
    # only the band's bounding box and the reach around it: outside it the result is empty
    bx, by, bw, bh = cv2.boundingRect(band)
    r = cfg.learn_reach_px + 1
    x0, y0 = max(bx - r, 0), max(by - r, 0)
    box = np.s_[y0 : by + bh + r, x0 : bx + bw + r]
    inside = band[box] > 0
    hsv = cv2.cvtColor(restored[box], cv2.COLOR_BGR2HSV_FULL)
    px = hsv[inside]
    sat = float(np.median(px[:, 1]))
    if sat < cfg.learn_min_sat:
        return None
    lo, hi = hue_arc(px[px[:, 1] >= 0.5 * sat, 0], cfg.learn_keep)
    own = RoiConfig(hue_min=max(lo - 2.0, 0.0) if lo <= hi else lo, hue_max=min(hi + 2.0, 255.0),
                    sat_min=int(0.5 * sat), val_min=10)  # fmt: skip
    k = 2 * cfg.learn_reach_px + 1
    near = cv2.dilate(band[box], np.ones((k, k), np.uint8))
    out = np.zeros_like(band)
    out[box] = cv2.bitwise_and(band_mask(restored[box], own), near)
    return out if cv2.countNonZero(out) >= 0.5 * inside.sum() else None


def colour_free_pass(
    detectors: tuple[PipeDetector2D, PipeDetector2D],
    shape: ShapeRoi,
    masks: tuple[np.ndarray | None, np.ndarray | None],
    dets: list[Detection2D | None],
    images: tuple[np.ndarray, np.ndarray],
) -> list[Detection2D | None]:
    """The pair's images without lines (None: not tried) searched in the stereo height ROI.

    The ROI's time (`shape.ms`) is split between the two images' `times_ms["shape"]`; the
    reason of an image still without lines names both ROIs' failures.
    """
    out: list[Detection2D | None] = []
    bands = (shape.left, shape.right)
    for det, img, m, d, band in zip(detectors, images, masks, dets, bands, strict=True):
        if d is not None and d.found:
            out.append(d)
            continue
        rc = det.roi_camera
        empty = np.zeros((rc.height, rc.width), np.uint8)
        new = det.detect(img, m, empty if band is None else band)
        why = new.diagnostics.reason if shape.reason is None else shape.reason
        if d is not None:
            why = f"{d.diagnostics.reason}; shape: {why}"
        times = {**new.diagnostics.times_ms, "shape": shape.ms / 2.0}
        diag = replace(new.diagnostics, reason=None if new.found else why, times_ms=times)
        out.append(replace(new, diagnostics=diag))
    return _seen_by_both(out)


def _seen_by_both(dets: list[Detection2D | None]) -> list[Detection2D | None]:
    """The pair's detections, without height-ROI lines that only one image has.

    The height ROI is what both cameras see standing above the floor: lines from it in one
    image only, the other finding nothing, are not checked by the pair (one image's two limb
    planes give an axis for any band of the right width: a box's face, a rope), so they are
    dropped. Colour lines in one image (MARIS' path) are kept.
    """
    found = [d is not None and d.found for d in dets]
    if sum(found) != 1:
        return dets
    i = found.index(True)
    d = dets[i]
    if d is None or d.diagnostics.roi_mode != "shape":
        return dets
    why = "shape: limbs in this image only, none in the other (not checked by the pair)"
    out = list(dets)
    out[i] = replace(d, lines=None, diagnostics=replace(d.diagnostics, reason=why))
    return out


def tracked_roi(
    restored: np.ndarray,
    cfg: RoiConfig,
    arm_box: np.ndarray | None,
    pred: PredictedLines,
    lut_box: np.ndarray,
    kind: str,
) -> RoiResult:
    """The ROI of a tracked band box: the hue band ("colour"), or the predicted pipe ("shape").

    Args:
        restored: (h, w, 3) uint8 colour-restored box at ROI resolution.
        cfg: the ROI settings (`mode` decides).
        arm_box: (h, w) bool arm pixels of the box, or None.
        pred: the predicted lines.
        lut_box: (h, w, 2) undistorted full-resolution pixels of the box's pixels.
        kind: the ROI the tracked lines were detected in.
    """
    if kind == "colour":
        return find_roi(restored, cfg, arm_box, shape_stats=False)
    m = predicted_pipe_mask(pred, lut_box)
    if arm_box is not None:
        m &= ~arm_box
    return RoiResult(m, m, (), None if m.any() else "no predicted pipe in the box")
