"""Tracking: the pipe's lines searched only in narrow bands around their predicted positions.

Given the limb and terminal lines predicted for this frame (`PredictedLines`, undistorted
pixels of the camera's K, the pipe on their positive side), the search skips what the
per-frame detection does to find the pipe at all (the coarse lines from the ROI blob and the
wide first pass of summed profiles):

1. `band_box`: the bounding box, at ROI resolution, of the predicted pipe and its bands
   (None when the prediction leaves the image); the caller restores the colour and runs the
   ROI (`pipevision.vision.image.roi.find_roi`) on that box only.
2. `search_bands`: the ROI test (the ROI must fill at least `min_fill` of the predicted pipe),
   the stations along the ROI's extent near the predicted axis (every `station_step_px`), per
   limb one pass of +- `band_px` around the prediction (the median offset and a Tukey fit with
   a wide cut-off absorb the prediction error; after a wide band, the detection's final
   narrow pass), all in one call of `band_fits.track_limbs`; the limb pair test and the
   terminals (`pipevision.vision.edges.find.pair_limbs`: narrow passes around a predicted
   terminal, the detection's search at an end without one).

Too few edge samples, a failed ROI test or a failed pair test returns the reason: the caller
falls back to the full-frame detection. The kernels look the band box's ROI up where it is
(`SearchFrame.roi_at`, `band_kernels.mask_at`).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from pipevision.camera import CameraModel
from pipevision.errors import ConfigError
from pipevision.vision.edges import band_fits as bf
from pipevision.vision.edges import band_kernels as bk
from pipevision.vision.edges.find import pair_limbs
from pipevision.vision.edges.limbs import limb_of, roi_points
from pipevision.vision.edges.profiles import SearchFrame, lens_of, offsets_of, settings_of
from pipevision.vision.edges.types import EdgeConfig, EdgeResult, Line2D


@dataclass(frozen=True)
class BandConfig:
    """The search bands of the tracking mode; lengths in full-resolution pixels."""

    band_px: float = 5.0  # half-width of a limb's band while the track has a velocity
    first_band_px: float = 14.0  # ... on the first tracked frame (no velocity yet)
    station_step_px: float = 4.0  # spacing of the profiles along a limb (as the detection)
    extend_px: float = 40.0  # the box reaches this far beyond the last frame's extent
    min_fill: float = 0.6  # the ROI test: fraction of the predicted pipe inside the ROI
    min_samples: int = 12  # fewest edge samples per limb (else: fall back to detection)

    def __post_init__(self) -> None:
        if not (0.0 < self.band_px <= self.first_band_px and self.station_step_px > 0):
            raise ConfigError(
                "BandConfig needs 0 < band_px <= first_band_px and station_step_px > 0, got "
                f"{self.band_px}, {self.first_band_px}, {self.station_step_px}"
            )
        if not 0.0 <= self.min_fill <= 1.0:
            raise ConfigError(f"BandConfig.min_fill must be in [0, 1], got {self.min_fill}")


@dataclass(frozen=True)
class PredictedLines:
    """One image's predicted pipe lines (undistorted pixel frame of the camera's K)."""

    limbs: tuple[np.ndarray, np.ndarray]  # two (3,) limb lines, the pipe on their positive side
    terminals: tuple[np.ndarray, ...]  # (3,) predicted terminal lines (0, 1 or 2)
    extent: np.ndarray  # (4, 2) the last frame's limb endpoints [px]
    band_px: float  # half-width of the limb bands [px]

    @functools.cached_property
    def axis(self) -> tuple[np.ndarray, np.ndarray] | None:
        """(oa (6,), the limbs' offsets along m at o and the extent along t (4,)), or None.

        The predicted pipe's frame (`band_kernels.axis_frame`); None: degenerate.
        """
        ok, oa, ext = bk.axis_frame(np.array(self.limbs, float), np.asarray(self.extent, float))
        return (oa, ext) if ok else None


def band_box(
    pred: PredictedLines,
    camera: CameraModel,
    roi_size: tuple[int, int],
    cfg: BandConfig,
    reach_px: float,
) -> tuple[int, int, int, int] | None:
    """(x0, y0, x1, y1) at ROI resolution of the predicted pipe with its bands, or None.

    The box is clipped to the image of `roi_size` (width, height) [ROI px]; x1, y1 exclusive;
    it reaches `reach_px` beyond the ends (the terminal search's). None: the prediction is
    degenerate or leaves the image.
    """
    if pred.axis is None:
        return None
    oa, (s_0, s_1, a_lo, a_hi) = pred.axis
    along = cfg.extend_px + reach_px
    a = np.array([a_lo - along, a_hi + along])
    s = np.array([min(s_0, s_1) - pred.band_px - 4.0, max(s_0, s_1) + pred.band_px + 4.0])
    w, h = roi_size
    scale = w / camera.width
    ext = bk.box_extent(oa, a, s, 0.5 * (s_0 + s_1), lens_of(camera))
    lo_uv, hi_uv, mid = ext[0:2] * scale, ext[2:4] * scale, ext[4:6] * scale
    if not (np.all(np.isfinite(lo_uv)) and np.all(np.isfinite(hi_uv))):
        return None  # a prediction the lens cannot image (a bad track): as leaving the image
    x0, y0 = math.floor(lo_uv[0]) - 2, math.floor(lo_uv[1]) - 2
    x1, y1 = math.ceil(hi_uv[0]) + 3, math.ceil(hi_uv[1]) + 3
    x0, y0, x1, y1 = max(x0, 0), max(y0, 0), min(x1, w), min(y1, h)
    if x1 - x0 < 4 or y1 - y0 < 4 or not (0 <= mid[0] < w and 0 <= mid[1] < h):
        return None  # too small, or the predicted pipe's middle is not in the image
    return x0, y0, x1, y1


def search_bands(
    frame: SearchFrame,
    pred: PredictedLines,
    box: tuple[int, int, int, int],
    lut: np.ndarray,
    edge_cfg: EdgeConfig,
    cfg: BandConfig,
) -> EdgeResult:
    """The pipe's lines near their prediction (module docstring), or why they were not found.

    `frame`'s ROI is that of the band `box` only (`band_box`), `lut` the undistortion table
    of the ROI resolution (`undistortion_table`). The `EdgeResult` has blob index 0 when found.
    """
    if pred.axis is None:
        return EdgeResult(None, "prediction: the limbs are not near parallel", -1)
    oa, (s_0, s_1, _, _) = pred.axis
    s_lo, s_hi = min(s_0, s_1), max(s_0, s_1)
    width = s_hi - s_lo
    x0, y0, x1, y1 = box
    # (contiguous either way: the one compiled signature `warm_up` builds)
    roi = frame.roi if frame.roi_at is not None else np.ascontiguousarray(frame.roi[y0:y1, x0:x1])
    if frame.roi_at is not None and (
        frame.roi_at[:2] != (x0, y0) or roi.shape != (y1 - y0, x1 - x0)
    ):
        raise ValueError(f"the frame's ROI is not that of the band box {box}")
    R = roi_points(roi, lut[y0:y1, x0:x1])
    if len(R) < 10:
        return EdgeResult(None, f"ROI test: {len(R)} ROI pixels in the band box", -1)
    s_lim, step = np.array([s_lo, s_hi]), 2.0 * cfg.station_step_px
    n_near, lo, hi, fill = bk.roi_fill(frame.image, R, oa, s_lim, _FILL_ACROSS, step)
    if n_near < 10:
        return EdgeResult(None, "ROI test: no ROI pixels between the predicted limbs", -1)
    if fill < cfg.min_fill:
        return EdgeResult(
            None,
            f"ROI test: the ROI fills {fill:.0%} of the predicted pipe (min {cfg.min_fill:.0%})",
            -1,
        )
    trim = max(edge_cfg.end_trim * width, 2.0)
    a = np.arange(lo + trim, hi - trim + 1e-9, cfg.station_step_px)
    limbs, why = _track_limbs(frame, pred, oa, a, width, edge_cfg, cfg)
    if limbs is None:
        return EdgeResult(None, why, -1)
    lines, why = pair_limbs(frame, limbs[0], limbs[1], R, edge_cfg, tuple(pred.terminals),
                            pred.band_px)  # fmt: skip
    if lines is None:
        return EdgeResult(None, why, -1)
    return EdgeResult(lines, None, 0)


_FILL_ACROSS = np.linspace(0.15, 0.85, 5)  # where across the predicted pipe the fill is tested


def _track_limbs(
    frame: SearchFrame,
    pred: PredictedLines,
    oa: np.ndarray,
    a: np.ndarray,
    width: float,
    edge_cfg: EdgeConfig,
    cfg: BandConfig,
) -> tuple[list[Line2D] | None, str]:
    """Both limbs near their predicted lines, from one +- band pass over both.

    When the band was the wide first one, one more narrow pass follows around each fit.
    """
    band = pred.band_px
    probe = min(max(0.3 * width, 2.0), 8.0)
    need = max(edge_cfg.min_points, cfg.min_samples)
    status, counts, lines, ends, info, inl = bf.track_limbs(
        frame.image, np.array(pred.limbs, float), oa, probe,
        np.ascontiguousarray(a, dtype=float), offsets_of((-band, band), edge_cfg.sample_step_px),
        need, band > cfg.band_px, settings_of(edge_cfg),
    )  # fmt: skip
    out = []
    m0 = int(info[0, 0]) if status[0] == bk.Outcome.FOUND else 0
    for k in range(2):
        pts = inl[:m0] if k == 0 else inl[m0:]
        n_try, n_keep = (int(c) for c in counts[k])
        limb, why = limb_of(status[k], n_keep, lines[k], pts, ends[k], info[k], n_try)
        if limb is None:
            return None, f"limb {k}: {why}"
        out.append(limb)
    return out, ""
