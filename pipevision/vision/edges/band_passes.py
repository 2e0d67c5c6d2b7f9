"""The tracking mode's passes through the compiled kernels of `band_kernels`, numpy in and out.

`compiled(camera)` says whether a camera's lens model is compiled (radial-tangential); for an
equidistant camera the callers use the detection's passes (`profiles.profile_edges`,
`terminals._terminal`) instead.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from pipevision.camera import CameraModel
from pipevision.vision.edges import band_kernels as bk
from pipevision.vision.edges.profiles import SearchFrame
from pipevision.vision.edges.types import EdgeConfig, Line2D

_NO_ARM = np.zeros((1, 1), bool)


def compiled(camera: CameraModel) -> bool:
    """True when `band_kernels` has the camera's lens model."""
    return camera.distortion_model != "equidistant"


@lru_cache(maxsize=8)
def _lens(camera: CameraModel) -> tuple[np.ndarray, np.ndarray]:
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


def band_edges(
    frame: SearchFrame,
    centres: np.ndarray,
    normals: np.ndarray,
    window: tuple[float, float],
    cfg: EdgeConfig,
    smooth_stations: bool,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """`profiles.profile_edges` (no offsets) in one compiled call; (points, strengths, ok).

    `normals` is (N, 2), one direction per profile.
    """
    lens, D = _lens(frame.camera)
    arm, has_arm = _arm(frame)
    n = len(centres)
    return bk.band_pass(
        np.ascontiguousarray(frame.bgr), frame.gains.astype(np.float32), lens, D,
        np.ascontiguousarray(centres, dtype=float), np.ascontiguousarray(normals, dtype=float),
        np.zeros(n), _offsets(window, cfg.sample_step_px), arm, has_arm, frame.scale,
        cfg.min_chroma, smooth_stations,
    )  # fmt: skip


def band_terminal(
    frame: SearchFrame,
    upper: Line2D,
    lower: Line2D,
    o: np.ndarray,
    t_out: np.ndarray,
    m: np.ndarray,
    a_end: float,
    cfg: EdgeConfig,
    band_px: float,
) -> Line2D | None:
    """The terminal near its predicted apex o + a_end t_out (`terminals._terminal`), or None."""
    lens, D = _lens(frame.camera)
    arm, has_arm = _arm(frame)
    limbs = np.array([upper.line, lower.line], float)
    oa = np.array([o[0], o[1], t_out[0], t_out[1], m[0], m[1], a_end], float)
    weakest = cfg.terminal_rel_gradient * min(upper.contrast, lower.contrast)
    par = np.array([cfg.terminal_span, cfg.terminal_search_px, cfg.terminal_search_width,
                    cfg.border_px, cfg.arm_px, cfg.min_chroma, cfg.tukey_px, weakest])  # fmt: skip
    status, line, ends, info = bk.terminal_pass(
        np.ascontiguousarray(frame.bgr), frame.gains.astype(np.float32), lens, D, arm, has_arm,
        frame.scale, limbs,
        oa, _fractions(cfg.terminal_stations), _offsets((-band_px, band_px), cfg.sample_step_px),
        par,
    )  # fmt: skip
    if status != 0:
        return None
    return Line2D(line, ends, int(info[0]), float(info[1]), float(info[2]))


def warm_up() -> None:
    """Load (or compile) the kernels for the argument types the tracking mode passes."""
    cam = CameraModel(8, 8, np.array([[8.0, 0, 4], [0, 8.0, 4], [0, 0, 1]]), np.zeros(5))
    roi = np.zeros((4, 4), bool)
    roi[1:3] = True
    cfg = EdgeConfig()
    for arm in (None, ~roi):
        frame = SearchFrame(np.full((8, 8, 3), 128, np.uint8), np.ones(3), cam, 0.5, roi, arm)
        centres = np.array([[3.0, 2.0 + i] for i in range(4)])
        normals = np.repeat(np.array([[0.0, 1.0]]), 4, axis=0)
        band_edges(frame, centres, normals, (-1.0, 1.0), cfg, True)
        line = Line2D(np.array([0.0, 1.0, -2.0]), np.zeros((2, 2)), 12, 0.1, 10.0)
        low = Line2D(np.array([0.0, -1.0, 6.0]), np.zeros((2, 2)), 12, 0.1, 10.0)
        band_terminal(frame, line, low, np.array([4.0, 4.0]), np.array([1.0, 0.0]),
                      np.array([0.0, 1.0]), 1.0, cfg, 2.0)  # fmt: skip
