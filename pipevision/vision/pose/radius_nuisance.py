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
from numba import njit

from pipevision.vision.pose.axis_basis import axis_covariance, perpendicular_basis
from pipevision.vision.pose.axis_kernel import refine_axis
from pipevision.vision.pose.cylinder import Axis


def radius_sigma_of(axis: Axis, default_m: float, floor_m: float) -> float:
    """The effective radius error's sigma [m]: (r_fit - r)^2 less its noise, or the default.

    The default also when the free radius is less certain than it (its sigma above
    `default_m`: a far pipe, a short baseline): its r_fit then says nothing of the bias.
    """
    if not radius_measured(axis, default_m):
        return float(max(default_m, floor_m))
    assert axis.radius_fit is not None and axis.radius_sigma is not None
    s2 = (axis.radius_fit - axis.radius) ** 2 - axis.radius_sigma**2
    return float(np.sqrt(max(s2, floor_m**2)))


def radius_measured(axis: Axis, default_m: float) -> bool:
    """Whether the free-radius fit measured the radius to within the default's sigma."""
    return (
        axis.radius_fit is not None
        and axis.radius_sigma is not None
        and (axis.radius_sigma <= default_m)
    )


def pooled_radius(axis: Axis, sigma_m: float) -> tuple[float, float]:
    """The radius the known one and the limbs' width agree on, and its error's sigma [m].

    The known radius, whose effective error has sigma `sigma_m` (`radius_sigma_of`), and the
    free fit's `radius_fit` with its own sigma pooled by inverse variance. Where the edges are
    biased outwards together (a lamp's shadow on the floor beside each limb, less than the blur
    wide) r_fit measures the bias and the pool follows it: the range stays that of stereo, not
    (range / radius) x the bias away. Where r_fit is noise, the floor on `sigma_m` keeps the
    known radius. Without a free fit: the known radius and `sigma_m`.
    """
    if axis.radius_fit is None or axis.radius_sigma is None or not sigma_m > 0:
        return axis.radius, sigma_m
    w_known, w_fit = sigma_m**-2, axis.radius_sigma**-2
    r = (w_known * axis.radius + w_fit * axis.radius_fit) / (w_known + w_fit)
    return float(r), float((w_known + w_fit) ** -0.5)


def moved_to(
    axis: Axis, refit: Callable[[float], tuple[np.ndarray, np.ndarray] | None], r: float
) -> Axis:
    """`axis` refitted at radius r (`refit_from`), its direction kept; as it was if that fails."""
    out = refit(r)
    if out is None:
        return axis
    p, u = out
    return replace(axis, point=p, direction=u if u @ axis.direction >= 0 else -u, radius=r)


def pooled(
    axis: Axis, sigma_m: float, planes: np.ndarray, centres: np.ndarray, normal_covs: np.ndarray
) -> tuple[Axis, float]:
    """The known-radius fit `axis` refitted at `pooled_radius`, and the pool's sigma [m].

    As it was, and `sigma_m`, when there is nothing to pool (no free fit) or the refit fails.
    """
    r, s = pooled_radius(axis, sigma_m)
    if r == axis.radius:
        return axis, sigma_m
    moved = moved_to(axis, refit_from(axis, planes, centres, normal_covs), r)
    return (moved, s) if moved is not axis else (axis, sigma_m)


def refit_from(
    axis: Axis, planes: np.ndarray, centres: np.ndarray, normal_covs: np.ndarray
) -> Callable[[float], tuple[np.ndarray, np.ndarray] | None]:
    """The known-radius fit's (point, direction) at another radius, by the compiled loop.

    A few Gauss-Newton steps from `axis`: what `fit_axis` would return, without its set-up.
    """
    N, dd, C, S = _kernel_arrays(planes, centres, normal_covs)
    w = np.ones(len(dd))

    def refit(r: float) -> tuple[np.ndarray, np.ndarray] | None:
        try:
            p, u, *_ = refine_axis(
                N, dd, C, w, float(r), 1.0, axis.reference, axis.point, axis.direction, True,
                2.0, 4, S,
            )  # fmt: skip
        except np.linalg.LinAlgError:
            return None
        return p, u

    return refit


def covariance_at(
    axis: Axis, planes: np.ndarray, centres: np.ndarray, normal_covs: np.ndarray
) -> Axis:
    """The known-radius fit `axis` with the covariance and chi2 of other normal covariances.

    The normal matrix at the fitted axis, its robust weights kept: not a refit, the estimate
    stays and only its noise model changes (`pipeline`: the lines' bias from the radius').
    """
    N, dd, C, S = _kernel_arrays(planes, centres, normal_covs)
    w = np.ascontiguousarray(axis.weights, float)
    try:
        _, _, _, e, H = refine_axis(
            N, dd, C, w, float(axis.radius), 1.0, axis.reference, axis.point, axis.direction,
            False, 2.0, 0, S,
        )  # fmt: skip
        cov_theta = np.linalg.inv(H)
    except np.linalg.LinAlgError:
        return axis
    u = axis.direction
    cov = axis_covariance(cov_theta, axis.point, u, perpendicular_basis(u), axis.reference)
    return replace(axis, cov=0.5 * (cov + cov.T), chi2=float(np.sum(e * e)))


def _kernel_arrays(
    planes: np.ndarray, centres: np.ndarray, normal_covs: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(unit normals, offsets, centres, normal covariances) as `refine_axis` takes them."""
    P = np.asarray(planes, float)
    nrm = np.linalg.norm(P[:, :3], axis=1)
    N, dd = np.ascontiguousarray(P[:, :3] / nrm[:, None]), np.ascontiguousarray(P[:, 3] / nrm)
    return N, dd, np.ascontiguousarray(centres, float), np.ascontiguousarray(normal_covs, float)


def with_radius_uncertainty(
    axis: Axis,
    refit: Callable[[float], tuple[np.ndarray, np.ndarray] | None],
    sigma_m: float,
    step_m: float = 1e-5,
    cov_scale: float = 1.0,
) -> Axis:
    """The axis with its covariance times `cov_scale`, plus g g^T sigma_m^2 (module docstring).

    Args:
        axis: the known-radius fit.
        refit: the same fit's (point, direction) at another radius [m] (`refit_from`; None
            when it fails: the axis is returned, its covariance scaled).
        sigma_m: the effective radius error's sigma [m].
        step_m: the forward difference's step [m] (one refit: the fit is smooth in r).
        cov_scale: a factor on the fit's own covariance, before the radius term (`pipeline`:
            chi2 / dof when the planes disagree beyond their noise); 1: none.
    """
    plus = refit(axis.radius + step_m)
    if plus is None or sigma_m <= 0:
        return axis if cov_scale == 1.0 else replace(axis, cov=axis.cov * cov_scale)
    p_plus, d_plus = plus
    cov = _plus_radius_term(
        axis.cov, float(cov_scale), axis.point, axis.direction, p_plus, d_plus, float(step_m),
        float(sigma_m**2),
    )  # fmt: skip
    return replace(axis, cov=cov)


@njit(cache=True, nogil=True)
def _plus_radius_term(
    cov: np.ndarray, scale: float, p: np.ndarray, u: np.ndarray, p_plus: np.ndarray,
    u_plus: np.ndarray, step: float, var: float,
) -> np.ndarray:  # fmt: skip
    """(6, 6) symmetrised cov scale + var g g^T, g = ([p+; u+] - [p; u]) / step, u+ turned to u.

    `with_radius_uncertainty`'s arithmetic, element by element as numpy's (np.outer, the sums):
    the same numbers (tests/test_compiled_axis.py).
    """
    sign = 1.0 if u_plus @ u >= 0 else -1.0
    g = np.empty(6)
    for i in range(3):
        g[i] = (p_plus[i] - p[i]) / step
        g[3 + i] = (sign * u_plus[i] - u[i]) / step
    out = np.empty((6, 6))
    for i in range(6):
        for j in range(6):
            out[i, j] = cov[i, j] * scale + var * (g[i] * g[j])
    return 0.5 * (out + out.T)
