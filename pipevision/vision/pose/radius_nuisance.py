"""The known radius as an uncertain nuisance: what an edge bias common to the limbs does.

With the radius known, the limbs' width fixes the range; a bias of every limb edge inwards or
outwards (the blurred edge of a shaded cylinder sits where the shading puts its gradient
peak) acts exactly as a radius error and moves the axis along the line of sight by
(range / radius) x that error, far more than the edges' noise. Its size is measured in the
frame itself when both cameras see the limbs: the fit with the radius free (stereo fixes the
range) gives r_fit, and the effective radius error's variance is estimated by the method of
moments as (r_fit - r)^2 - sigma_r_fit^2 (r_fit's own noise removed: in clear water it is
larger than the bias), at least floor^2; otherwise a configured sigma. The axis covariance
then gains g g^T sigma^2, g = d[point; direction] / dr by a forward difference of the
known-radius fit.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace

import numpy as np

from pipevision.vision.pose.cylinder import Axis


def radius_sigma_of(axis: Axis, default_m: float, floor_m: float) -> float:
    """The effective radius error's sigma [m]: (r_fit - r)^2 less its noise, or the default."""
    if axis.radius_fit is None or axis.radius_sigma is None:
        return float(max(default_m, floor_m))
    s2 = (axis.radius_fit - axis.radius) ** 2 - axis.radius_sigma**2
    return float(np.sqrt(max(s2, floor_m**2)))


def with_radius_uncertainty(
    axis: Axis, refit: Callable[[float], Axis | None], sigma_m: float, step_m: float = 1e-5
) -> Axis:
    """The axis with g g^T sigma_m^2 added to its covariance (module docstring).

    Args:
        axis: the known-radius fit.
        refit: the same fit at another radius [m] (None when it fails: the axis is returned).
        sigma_m: the effective radius error's sigma [m].
        step_m: the forward difference's step [m] (one refit: the fit is smooth in r).
    """
    plus = refit(axis.radius + step_m)
    if plus is None or sigma_m <= 0:
        return axis
    d_plus = plus.direction if plus.direction @ axis.direction >= 0 else -plus.direction
    g = np.concatenate([plus.point - axis.point, d_plus - axis.direction]) / step_m
    cov = axis.cov + sigma_m**2 * np.outer(g, g)
    return replace(axis, cov=0.5 * (cov + cov.T))
