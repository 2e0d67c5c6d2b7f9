"""The edge stage's lines (a fitted line, a pipe's contour lines), their geometry, its settings.

The geometry: direction, upper/lower order, angles, crossings. Lines live in the UNDISTORTED
pixel frame of the camera's K: a line l = (a, b, c), with a^2 + b^2 = 1, holds the undistorted
pixels x = K @ (x_n, y_n, 1) of the normalised points (x_n, y_n) on it, l @ x = 0; the plane
through the camera centre that projects onto it is K^T l (`pipevision.camera.back_project_line(l,
K @ [I | 0])`). Every line is signed so that the pipe lies on its positive side.
`pipevision.vision.edges.find` re-exports these names.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from pipevision.errors import DegenerateGeometry, check_non_negative


@dataclass(frozen=True)
class Line2D:
    """One fitted image line, undistorted pixel frame of the camera's K (module docstring)."""

    line: np.ndarray  # (3,) (a, b, c), a^2 + b^2 = 1, the pipe on the positive side
    endpoints: np.ndarray  # (2, 2) extent of the supporting edge points on the line [px]
    n_points: int  # edge points the fit kept
    rms_px: float  # RMS distance of the kept points from the line [px]
    contrast: float  # median edge strength (colour-projected gradient) [grey level / px]
    points: np.ndarray | None = None  # (n, 2) the kept edge points [px] (limbs), or None


@dataclass(frozen=True)
class PipeLines:
    """The pipe's contour lines in one image (see the module docstring for the frame).

    `upper` and `lower` are the two limbs: with the pipe's image direction taken left to
    right, `upper` is the limb with the smaller v (for a vertical pipe, the right-hand one;
    `split_upper_lower`). `terminals` are tangents of the
    end cap outlines at their outermost points (none, one or both ends), strongest first;
    their planes K^T l are tangent to the end cap rims (`pipevision.vision.pose.true_lines`).
    """

    upper: Line2D
    lower: Line2D
    terminals: tuple[Line2D, ...]
    width_px: float  # distance between the limbs at the middle of the seen pipe [px]

    @property
    def terminal(self) -> Line2D | None:
        """The strongest terminal line, or None when no end is seen."""
        return self.terminals[0] if self.terminals else None


@dataclass(frozen=True)
class EdgeConfig:
    """Profile search and fit settings; lengths in full-resolution pixels."""

    station_step_px: float = 4.0  # spacing of the profiles along a line
    search_px: float = 10.0  # first pass: profile length outside the coarse edge, at least
    search_width: float = 0.4  # ... or this many pipe widths (a dark underside is not in the ROI)
    inner_px: float = 6.0  # first pass: profile length inside the coarse edge
    strong_fraction: float = 0.5  # a limb edge is the innermost peak this strong (of the max)
    noise_factor: float = 1.5  # ... and this many times the profile's median gradient
    min_chroma: float = 0.03  # chromaticity change of a material edge (not shadow, not grout)
    refine_px: float = 3.0  # second pass: half-length around the first fit
    final_px: float = 2.0  # third pass: half-length around the second fit
    segment_agree_px: float = 2.0  # first-pass segments within this of their median offset
    sample_step_px: float = 0.5  # sampling step along a profile
    end_trim: float = 0.5  # drop limb stations within this many pipe widths of an end
    min_gradient: float = 2.0  # weakest accepted edge [grey level / px]
    rel_gradient: float = 0.35  # and at least this fraction of the line's median edge
    tukey_px: float = 1.5  # Tukey biweight cut-off of the robust fits [px]
    min_points: int = 12  # fewest edge points a limb needs
    min_coverage: float = 0.3  # fewest edge points as a fraction of the profiles tried
    max_pair_angle_deg: float = 12.0  # limbs must be this close to parallel
    min_width_px: float = 4.0  # narrowest pipe image
    min_elongation: float = 1.5  # a blob's principal axes ratio, below which it is no pipe
    terminal_search_px: float = 14.0  # profile length outside the ROI's end, at least
    terminal_search_width: float = 0.8  # ... or this many pipe widths
    terminal_strong_fraction: float = 0.3  # the end is the outermost peak this strong
    terminal_stations: int = 13  # profiles across the width at an end
    terminal_span: float = 0.45  # fraction of the width they cover (the cap outline curves)
    terminal_min_ratio: float = 2.5  # end edge / median gradient along its profiles (MARIS)
    terminal_rel_gradient: float = 0.3  # end edge / limb edge strength
    border_px: float = 4.0  # an end this close to the image border is cut by it
    arm_px: float = 6.0  # an end this close to the arm mask may be hidden by it
    # a brightening into the pipe with a darkening this strong (of it) within rim_reach_px
    # outside is a shaded cylinder's ramp inside its dark rim: the limb is that darkening
    # (`pipevision.vision.edges.rim`; 0: off, the colour path; the height ROI's shape.edge_rim)
    rim_onset: float = 0.0
    rim_reach_px: float = 3.0

    def __post_init__(self) -> None:
        """Check the rim test's settings (negative ones would silently turn it off)."""
        check_non_negative("edges.rim_onset", self.rim_onset, " (0: off)")
        check_non_negative("edges.rim_reach_px", self.rim_reach_px)


@dataclass(frozen=True)
class EdgeResult:
    """The lines of one image, or why there are none."""

    lines: PipeLines | None
    reason: str | None  # None when found
    blob_index: int  # which ROI blob gave the lines (-1: none)


def terminal_point(terminal: npt.ArrayLike, axis_line: npt.ArrayLike) -> np.ndarray:
    """(2,) pixel where a terminal line crosses the axis line (both homogeneous (3,))."""
    x = np.cross(np.asarray(terminal, float).reshape(3), np.asarray(axis_line, float).reshape(3))
    if abs(x[2]) < 1e-12:
        raise DegenerateGeometry("terminal and axis lines are parallel")
    return x[:2] / x[2]


def canonical_axis_direction(t: npt.ArrayLike) -> np.ndarray:
    """(2,) unit image direction t flipped so that t_u > 0 (or t_u == 0 and t_v > 0)."""
    v = np.asarray(t, dtype=float).reshape(2)
    v = v / np.linalg.norm(v)
    return np.array(canonical_sign(float(v[0]), float(v[1])))


def canonical_sign(tx: float, ty: float) -> tuple[float, float]:
    """(tx, ty) or its negation, the one with tx > 0 (or tx == 0 and ty > 0); any scale.

    The sign rule of `canonical_axis_direction` on scalars (numpy's per-call cost would
    dominate the few 2-vectors of a tracked frame).
    """
    return (-tx, -ty) if tx < 0 or (tx == 0 and ty < 0) else (tx, ty)


def split_upper_lower(l1: npt.ArrayLike, l2: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """Order two signed limb lines as (upper, lower).

    With the pipe's image direction t oriented left to right (`canonical_axis_direction`) and
    m = (-t_v, t_u) its normal (pointing down the screen for a horizontal pipe), the upper limb
    is the one whose normal (a, b), pointing into the pipe, has (a, b) @ m > 0: for a horizontal
    pipe, the limb with the smaller v. For a vertical pipe (t = (0, 1), m = (-1, 0)) it is the
    right-hand limb.
    """
    l1 = np.asarray(l1, dtype=float).reshape(3)
    l2 = np.asarray(l2, dtype=float).reshape(3)
    a1, b1, a2, b2 = float(l1[0]), float(l1[1]), float(l2[0]), float(l2[1])
    # both normals point into the pipe (nearly opposite): t along their difference, canonical
    tx, ty = canonical_sign(b1 - b2, a2 - a1)
    return (l1, l2) if a1 * -ty + b1 * tx > 0 else (l2, l1)  # (a1, b1) @ m, m = (-t_v, t_u)


def angle_between_lines_deg(l1: npt.ArrayLike, l2: npt.ArrayLike) -> float:
    """Unsigned angle [deg] between the directions of two lines (0-90)."""
    a1, b1 = (float(x) for x in np.asarray(l1, dtype=float).reshape(3)[:2])
    a2, b2 = (float(x) for x in np.asarray(l2, dtype=float).reshape(3)[:2])
    c = abs(a1 * a2 + b1 * b2) / (math.hypot(a1, b1) * math.hypot(a2, b2))
    return math.degrees(math.acos(min(max(c, 0.0), 1.0)))  # scalars: numpy's per-call cost
