"""The tracking mode's passes through the compiled kernels of `band_kernels`, numpy in and out.

`compiled(camera)` says whether a camera's lens model is compiled (radial-tangential); for an
equidistant camera the callers use the detection's passes (`profiles.profile_edges`,
`terminals._terminal`) instead.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from pipevision.camera import CameraModel
from pipevision.vision.edges import band_fits as bf
from pipevision.vision.edges import band_kernels as bk
from pipevision.vision.edges import band_terminals as bt
from pipevision.vision.edges.limbs import roi_points
from pipevision.vision.edges.profiles import SearchFrame
from pipevision.vision.edges.types import EdgeConfig, Line2D

_NO_ARM = np.zeros((1, 1), bool)


def compiled(camera: CameraModel) -> bool:
    """True when `band_kernels` has the camera's lens model."""
    return camera.distortion_model != "equidistant"


@lru_cache(maxsize=8)
def lens_of(camera: CameraModel) -> tuple[np.ndarray, np.ndarray]:
    """(fx, fy, cx, cy) and the distortion coefficients of a camera, as the kernels take them."""
    lens = np.array([camera.fx, camera.fy, camera.cx, camera.cy], float)
    return lens, np.array(camera.D, float)


@lru_cache(maxsize=16)
def _offsets(window: tuple[float, float], step: float) -> np.ndarray:
    """A pass's sample offsets, as `profiles.gradient_profiles` builds them."""
    k = np.arange(window[0] - 2 * step, window[1] + 2 * step + 1e-9, step)
    k.setflags(write=False)
    return k


@lru_cache(maxsize=4)
def _fractions(n: int) -> np.ndarray:
    lin = np.linspace(-1.0, 1.0, n)
    lin.setflags(write=False)
    return lin


def _arm(frame: SearchFrame) -> tuple[np.ndarray, bool]:
    return (_NO_ARM, False) if frame.arm is None else (frame.arm, True)


def _terminal_par(cfg: EdgeConfig, upper: Line2D, lower: Line2D) -> np.ndarray:
    """The settings vector of `band_terminals` (its module docstring)."""
    weakest = cfg.terminal_rel_gradient * min(upper.contrast, lower.contrast)
    return np.array([cfg.terminal_span, cfg.terminal_search_px, cfg.terminal_search_width,
                     cfg.border_px, cfg.arm_px, cfg.min_chroma, cfg.tukey_px, weakest,
                     cfg.inner_px, cfg.terminal_strong_fraction, cfg.noise_factor,
                     cfg.terminal_min_ratio, cfg.sample_step_px], float)  # fmt: skip


def band_find_terminals(
    frame: SearchFrame,
    upper: Line2D,
    lower: Line2D,
    R: np.ndarray,
    cfg: EdgeConfig,
    predicted: tuple[np.ndarray, ...],
    band_px: float,
) -> list[Line2D]:
    """`terminals.find_terminals` of a tracked image in one compiled call (the same lines)."""
    lens, D = lens_of(frame.camera)
    arm, has_arm = _arm(frame)
    pred = np.array(predicted, float).reshape(-1, 3)
    count, lines, ends, info = bt.find_terminals(
        np.ascontiguousarray(frame.bgr), frame.gains.astype(np.float32), lens, D, arm, has_arm,
        frame.scale, np.array([upper.line, lower.line], float),
        np.concatenate([upper.endpoints, lower.endpoints]).astype(float),
        np.ascontiguousarray(R, dtype=float), pred, _fractions(cfg.terminal_stations),
        float(band_px), np.array([cfg.refine_px, cfg.final_px], float),
        _terminal_par(cfg, upper, lower),
    )  # fmt: skip
    return [Line2D(lines[i], ends[i], int(info[i, 0]), float(info[i, 1]), float(info[i, 2]))
            for i in range(count)]  # fmt: skip


@dataclass(frozen=True)
class TrackedLimbs:
    """Both limbs' searches near their predictions (`band_fits.track_limbs`)."""

    status: np.ndarray  # (2,) 0 found, 1 few stations, 2 few edges, 3 few points on the line
    counts: np.ndarray  # (2, 2) stations inside the ROI, edges kept
    lines: np.ndarray  # (2, 3) the fitted lines (the pipe on their positive side)
    inliers: np.ndarray  # (2,) edge points within the Tukey cut-off of each line
    limbs: tuple[Line2D | None, Line2D | None]  # the limbs of status 0
    stations: tuple[np.ndarray, np.ndarray]  # (n, 2) each limb's stations inside the ROI


def band_limbs(
    frame: SearchFrame,
    predicted: tuple[np.ndarray, np.ndarray],
    o_t_m: np.ndarray,
    probe_px: float,
    a: np.ndarray,
    band_px: float,
    cfg: EdgeConfig,
    min_samples: int,
) -> TrackedLimbs:
    """Both limbs from one band pass around their predicted lines, in one compiled call.

    Args:
        frame: the image searched.
        predicted: the two predicted limb lines (3,).
        o_t_m: (6,) the predicted axis frame: origin, direction along, direction across.
        probe_px: how far inside a limb a station's ROI test looks [px].
        a: (A,) station positions along the axis [px].
        band_px: half-width of the band [px].
        cfg: edge settings.
        min_samples: fewest edge samples per limb.
    """
    lens, D = lens_of(frame.camera)
    arm, has_arm = _arm(frame)
    axis = np.append(np.asarray(o_t_m, float), probe_px)
    need = max(cfg.min_points, min_samples)
    par = np.array([cfg.min_chroma, cfg.min_gradient, cfg.rel_gradient, cfg.min_coverage,
                    cfg.tukey_px, cfg.min_points, need], float)  # fmt: skip
    status, counts, lines, ends, info, inl, stations = bf.track_limbs(
        np.ascontiguousarray(frame.bgr), frame.gains.astype(np.float32), lens, D,
        np.ascontiguousarray(frame.roi), frame.roi_placement(), arm, has_arm, frame.scale,
        np.array(predicted, float),
        axis, np.ascontiguousarray(a, dtype=float),
        _offsets((-band_px, band_px), cfg.sample_step_px), par,
    )  # fmt: skip
    out: list[Line2D | None] = [None, None]
    m0 = int(info[0, 0]) if status[0] == 0 else 0
    for j in range(2):
        if status[j] == 0:
            pts = inl[:m0] if j == 0 else inl[m0:]
            out[j] = Line2D(lines[j], ends[j], int(info[j, 0]), float(info[j, 1]),
                            float(info[j, 2]), pts)  # fmt: skip
    n0 = int(counts[0, 0])
    return TrackedLimbs(
        status,
        counts,
        lines,
        info[:, 0].astype(int),
        (out[0], out[1]),
        (stations[:n0], stations[n0:]),
    )


def warm_up() -> None:
    """Load (or compile) the kernels for the argument types the tracking mode passes.

    With `cache=True` that is a load from `__pycache__` (~0.3 s); the first compile of all of
    them takes ~10-25 s (load dependent). `PipeDetector2D` calls this once per process, on
    construction. numba invalidates a cached kernel only when its own file changes: after
    editing `kernels.py` (whose functions these call) the older caches are stale: `make test`
    and `make demo` drop them (`make numba-caches`).
    """
    cam = CameraModel(8, 8, np.array([[8.0, 0, 4], [0, 8.0, 4], [0, 0, 1]]), np.zeros(5))
    roi = np.zeros((4, 4), bool)
    roi[1:3] = True
    cfg = EdgeConfig()
    centres = np.array([[3.0, 2.0 + i] for i in range(4)])
    up = Line2D(np.array([0.0, 1.0, -2.0]), np.zeros((2, 2)), 12, 0.1, 10.0)
    low = Line2D(np.array([0.0, -1.0, 6.0]), np.zeros((2, 2)), 12, 0.1, 10.0)
    for arm in (None, ~roi):
        frame = SearchFrame(np.full((8, 8, 3), 128, np.uint8), np.ones(3), cam, 0.5, roi, arm)
        band_limbs(frame, (up.line, low.line), np.array([4.0, 4.0, 1.0, 0.0, 0.0, 1.0]), 1.0,
                   np.array([-1.0, 0.0, 1.0]), 2.0, cfg, 1)  # fmt: skip
        for pred in ((), (np.array([1.0, 0.0, -3.0]),)):
            band_find_terminals(frame, up, low, centres, cfg, pred, 2.0)
    # the band box and the ROI test (`band_search`), with the argument types it passes
    lens, D = lens_of(cam)
    oa = np.array([4.0, 4.0, 1.0, 0.0, 0.0, 1.0])
    bk.box_extent(oa, np.array([-2.0, 2.0]), np.array([-1.0, 1.0]), 0.0, lens, D)
    lut = np.zeros((4, 4, 2), np.float32)
    lut.setflags(write=False)  # as `profiles.undistortion_table`'s
    R = roi_points(np.ascontiguousarray(roi[1:3, 1:3]), lut[1:3, 1:3])
    at = np.array([0, 0, 4, 4], np.int64)
    bk.roi_fill(R, oa, np.array([-1.0, 1.0]), np.linspace(0.15, 0.85, 5), 8.0, roi, at, lens, D,
                0.5)  # fmt: skip
