"""Terminals: the pipe's end-cap outline at each end in view, as the tangent at its apex.

At each end of the pipe that is neither at the image border nor next to the arm, profiles
along the axis at `terminal_stations` stations across the width find the end cap's outline
(the outermost strong material edge of their sum, then two narrow per-profile passes around
it); a robust quadratic through the sub-pixel edges gives the outline's outermost point and
the tangent there. Its plane K^T l is tangent to the end cap rim (`pipevision.sim.true_lines`).
The search is compiled (`pipevision.vision.edges.band_terminals`), one call for both ends, of
the detection and of the tracked search (which first looks near each predicted terminal).
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from pipevision.vision.edges import band_terminals as bt
from pipevision.vision.edges.profiles import SearchFrame, settings_of
from pipevision.vision.edges.types import EdgeConfig, Line2D


@lru_cache(maxsize=4)
def _fractions(n: int) -> np.ndarray:
    """np.linspace(-1, 1, n): where the stations lie across the width."""
    lin = np.linspace(-1.0, 1.0, n)
    lin.setflags(write=False)
    return lin


def find_terminals(
    frame: SearchFrame,
    upper: Line2D,
    lower: Line2D,
    R: np.ndarray,
    cfg: EdgeConfig,
    predicted: tuple[np.ndarray, ...] = (),
    band_px: float = 6.0,
) -> list[Line2D]:
    """Terminal lines at the ends of the pipe that are neither cut by the border nor the arm.

    `R` (N, 2) are undistorted full-resolution pixels of the ROI: the ends searched are the
    extreme ones of those between the limbs. At an end with a `predicted` terminal line (3,)
    (tracking), narrow passes around the prediction are made first (+- `band_px`); the
    detection's search runs at that end when they find nothing.
    Returns 0, 1 or 2 lines, in no particular order.
    """
    weakest = cfg.terminal_rel_gradient * min(upper.contrast, lower.contrast)
    count, lines, ends, info = bt.find_terminals(
        frame.image, np.array([upper.line, lower.line], float),
        np.concatenate([upper.endpoints, lower.endpoints]).astype(float),
        np.ascontiguousarray(R, dtype=float), np.array(predicted, float).reshape(-1, 3),
        _fractions(cfg.terminal_stations), float(band_px), weakest, settings_of(cfg),
    )  # fmt: skip
    return [Line2D(lines[i], ends[i], int(info[i, 0]), float(info[i, 1]), float(info[i, 2]))
            for i in range(count)]  # fmt: skip
