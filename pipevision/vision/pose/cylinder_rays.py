"""Cylinder axis from limb rays that do not share a centre (cameras behind flat ports).

Behind a flat port the water rays of a limb's edge pixels start on the port's outer surface, at
different points, so they do not span one plane through a camera centre. Each is tangent to the
cylinder: distance(ray, axis) = r. For the ray o + s d (unit d) and the axis {p + s u}, with
m = d x u, the signed distance is D = (o - p) . m / |m| (sign fixed per ray by the start), and
the residual D - r [m].

Noise model: the ray's direction is perturbed by a small rotation about its origin, isotropic with
standard deviation `sigma_rad` / sqrt(w); at the tangent point, a distance L along the ray, that
moves it by L sigma, so a residual's standard deviation is L sigma_rad / sqrt(w). The refinement
is Gauss-Newton on the whitened residuals with Huber weights (IRLS), as `cylinder.fit_axis`, and
gives the axis covariance the same way.

The radius: known (fixed) by default. With `radius_sigma` and rays from both cameras it is a fifth
parameter with the prior r ~ N(radius, radius_sigma^2). Stereo then measures it: a sub-pixel edge
bias that narrows the pipe in both images by the same amount (blur and limb shading put the
gradient maximum ~0.1 px inside the silhouette) leaves the limbs' centre, and so the stereo depth,
in place, while a fixed radius turns that narrowing into depth (an error growing with range^2:
1 cm at 2.6 m). One camera's rays hardly measure r: it stays fixed there.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import numpy.typing as npt

from pipevision.errors import ArgumentError
from pipevision.vision.pose.axis_basis import (
    axis_covariance,
    canonical_direction,
    perpendicular_basis,
)
from pipevision.vision.pose.cylinder import Axis


def ray_axis_distance(
    Org: np.ndarray, D: np.ndarray, p: np.ndarray, u: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Signed distances (k,) [m] of rays (Org, D) (k, 3) from the line p + s u, and gradients.

    Returns (dist, grad_p (k, 3), grad_u (k, 3)); the sign is that of (o - p) . (d x u).
    """
    m = np.cross(D, u)
    mn = np.linalg.norm(m, axis=1)
    w = Org - p
    wd = np.cross(w, D)  # (o - p) . (d x u) = u . (w x d)
    dist = np.sum(wd * u, axis=1) / mn
    grad_p = -m / mn[:, None]
    du = np.sum(D * u, axis=1)
    # d|m|/du = (u - (d . u) d) / |m| for unit d
    grad_u = wd / mn[:, None] - (dist / mn**2)[:, None] * (u - du[:, None] * D)
    return dist, grad_p, grad_u


def _along(Org: np.ndarray, D: np.ndarray, p: np.ndarray, u: np.ndarray) -> np.ndarray:
    """(k,) distance [m] along each ray from its origin to its point closest to the axis."""
    w = Org - p
    b = D @ u
    den = np.maximum(1.0 - b * b, 1e-12)
    return np.maximum((b * (w @ u) - np.sum(w * D, axis=1)) / den, 1e-3)


def fit_axis_to_rays(
    origins: npt.ArrayLike,
    directions: npt.ArrayLike,
    radius: float,
    point: npt.ArrayLike,
    direction: npt.ArrayLike,
    *,
    cameras: npt.ArrayLike | None = None,
    weights: npt.ArrayLike | None = None,
    sigma_rad: float = 1e-3,
    reference: npt.ArrayLike | None = None,
    robust: str = "huber",
    huber_k: float = 2.0,
    max_iter: int = 30,
    radius_vif_max: float = 1e3,
    radius_sigma: float | None = None,
    noise: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
) -> Axis | None:
    """Fit the axis of a cylinder of known radius to k >= 4 tangent rays, from a start.

    Args:
        origins: (k, 3) ray origins in `cam` [m] (on the ports' outer surfaces).
        directions: (k, 3) ray directions in `cam` (normalised here).
        radius: known pipe radius r [m].
        point: (3,) the start's axis point [m] (e.g. the pinhole approximation's `fit_axis`).
        direction: (3,) the start's axis direction; the rays' signs are taken from the start.
        cameras: (k,) 0 for left-camera rays, 1 for right; None: all left.
        weights: (k,) relative confidences; default all 1.
        sigma_rad: standard deviation of a weight-1 ray's direction [rad] (~ sigma_px / f).
        reference: (3,) point [m] the returned axis point is closest to; default the origin.
        robust: "huber" or "none".
        huber_k: Huber threshold on each ray's whitened residual [sigma].
        max_iter: Gauss-Newton iterations at most.
        radius_vif_max: largest accepted variance inflation factor of the free radius.
        radius_sigma: prior standard deviation of the radius [m] (with rays of both cameras the
            radius is estimated about `radius`; the axis covariance includes its uncertainty);
            None keeps it fixed.
        noise: (origins, directions, factors) for the covariance only: the rays of the same
            pixels moved 1 px along their line's normal (k, 3) each, and (k, m) the pixels'
            shifts [px] per unit of m independent unit-variance sources (a line's offset and
            tilt, bias included: `pose.plane_noise`). The covariance is then the fit's
            sandwich for that correlated noise (each ray's residual moves by its 1 px
            difference times its shift) in place of the independent `sigma_rad` per ray.

    Returns:
        The Axis (`n_planes` counts the rays, `tilt_residuals` are zeros, `radius` the radius
        used: the estimate with `radius_sigma` and both cameras), or None when the rays do not
        determine it (the normal matrix is singular).
    """
    Org = np.asarray(origins, float).reshape(-1, 3)
    D = np.asarray(directions, float).reshape(-1, 3)
    k = len(Org)
    if k < 4 or D.shape != Org.shape or not (np.isfinite(Org).all() and np.isfinite(D).all()):
        raise ArgumentError(f"need finite (k, 3) origins and directions, k >= 4; got {Org.shape}")
    if robust not in ("huber", "none"):
        raise ArgumentError(f"robust must be 'huber' or 'none', got {robust!r}")
    if radius_sigma is not None and not radius_sigma > 0:
        raise ArgumentError(f"radius_sigma must be > 0 [m] or None, got {radius_sigma}")
    D = D / np.linalg.norm(D, axis=1, keepdims=True)
    w = np.ones(k) if weights is None else np.asarray(weights, float).reshape(k)
    cam_ids = np.zeros(k, int) if cameras is None else np.asarray(cameras, int).reshape(k)
    ref = np.zeros(3) if reference is None else np.asarray(reference, float).reshape(3)
    u = np.asarray(direction, float).reshape(3)
    u = u / np.linalg.norm(u)
    p = np.asarray(point, float).reshape(3)
    sign = np.sign(ray_axis_distance(Org, D, p, u)[0])
    sign[sign == 0] = 1.0

    def system(p: np.ndarray, u: np.ndarray, r: float) -> tuple[np.ndarray, ...]:
        dist, gp, gu = ray_axis_distance(Org, D, p, u)
        sig = sigma_rad * _along(Org, D, p, u) / np.sqrt(np.maximum(w, 1e-300))
        B = perpendicular_basis(u)
        J = np.column_stack([(gp @ B), (gu @ B)]) * (sign / sig)[:, None]
        return (sign * dist - r) / sig, J, sig, B

    free_r = radius_sigma is not None and len(set(cam_ids.tolist())) == 2
    r = float(radius)

    def normal(p: np.ndarray, u: np.ndarray, r: float, omega: np.ndarray) -> tuple[Any, ...]:
        """(H, gradient, e, sig, B) of the weighted system; with free_r, r is the 5th unknown."""
        e, J, sig, B = system(p, u, r)
        if free_r:
            J = np.column_stack([J, -1.0 / sig])
        H = J.T @ (J * omega[:, None])
        g = J.T @ (e * omega)
        if free_r:
            assert radius_sigma is not None
            H[4, 4] += 1.0 / radius_sigma**2  # the prior's residual (r - radius) / radius_sigma
            g[4] += (r - radius) / radius_sigma**2
        return H, g, e, sig, B, J

    omega = np.ones(k)
    for _ in range(max_iter):
        e = system(p, u, r)[0]
        if robust == "huber":
            omega = np.where(np.abs(e) <= huber_k, 1.0, huber_k / np.maximum(np.abs(e), 1e-300))
        H, g, e, _, B, _ = normal(p, u, r, omega)
        if np.linalg.cond(H) > 1e14:
            return None
        step = -np.linalg.solve(H, g)
        p = p + B @ step[:2]
        u = u + B @ step[2:4]
        u /= np.linalg.norm(u)
        if free_r:
            r += float(step[4])
        p = p + ((ref - p) @ u) * u
        if np.linalg.norm(step) < 1e-12:
            break
    H, _, e, sig, B, J = normal(p, u, r, omega)
    H_inv = np.linalg.inv(H)
    if noise is not None:
        H_inv = _sandwich(H_inv, J, e, sig, p, u, r, omega, sign, noise, radius_sigma)
    cov = axis_covariance(H_inv[:4, :4], p, u, B, ref)
    r_fit, r_sigma, note = _free_radius(system, p, u, r, omega, radius_vif_max)
    u, cov = canonical_direction(u, cov)
    used = sorted(set(cam_ids.tolist()))
    return Axis(
        point=p,
        direction=u,
        cov=0.5 * (cov + cov.T),
        residuals=e * sig,
        tilt_residuals=np.zeros(k),
        weights=omega,
        chi2=float(np.sum(omega * e * e)),
        dof=k - 4,
        radius=r,
        radius_fit=r_fit,
        radius_sigma=r_sigma,
        radius_note=note,
        n_planes=k,
        cameras_used="both" if len(used) == 2 else ("left" if used == [0] else "right"),
        method=("rays, radius prior, " if free_r else "rays, known-radius, ")
        + ("huber" if robust == "huber" else "least-squares"),
        reference=ref,
    )


def _sandwich(
    H_inv: np.ndarray, J: np.ndarray, e: np.ndarray, sig: np.ndarray, p: np.ndarray,
    u: np.ndarray, r: float, omega: np.ndarray, sign: np.ndarray,
    noise: tuple[np.ndarray, np.ndarray, np.ndarray], radius_sigma: float | None,
) -> np.ndarray:  # fmt: skip
    """H^-1 (J^T W F F^T W J + prior) H^-1: the fit's covariance for correlated ray noise.

    J, e, sig: the whitened system at the fit (J with the radius' column when it is free);
    F: the whitened residuals' response to the noise sources (`fit_axis_to_rays`'s `noise`).
    """
    O_s, D_s, factors = (np.asarray(a, float) for a in noise)
    k = len(omega)
    if O_s.shape != (k, 3) or D_s.shape != (k, 3) or factors.ndim != 2 or len(factors) != k:
        raise ArgumentError(
            f"noise: (k, 3) shifted origins and directions and (k, m) factors for k = {k} rays, "
            f"got {O_s.shape}, {D_s.shape}, {factors.shape}"
        )
    D_s = D_s / np.linalg.norm(D_s, axis=1, keepdims=True)
    moved = (sign * ray_axis_distance(O_s, D_s, p, u)[0] - r) / sig - e  # per px
    M = J.T @ ((omega * moved)[:, None] * factors)
    meat = M @ M.T
    if J.shape[1] == 5:  # the radius prior's residual
        assert radius_sigma is not None
        meat[4, 4] += 1.0 / radius_sigma**2
    return H_inv @ meat @ H_inv


def _free_radius(
    system, p: np.ndarray, u: np.ndarray, radius: float, omega: np.ndarray, vif_max: float
) -> tuple[float | None, float | None, str]:
    """Re-fit with the radius free: (radius [m], its sigma [m], note) or (None, None, reason)."""
    r = radius
    for _ in range(10):
        e, J4, sig, B = system(p, u, r)
        J = np.column_stack([J4, -1.0 / sig])
        H = J.T @ (J * omega[:, None])
        d = np.sqrt(np.diag(H))
        Hn = H / np.outer(d, d)
        if np.linalg.cond(Hn) > 1e15:
            return None, None, "the radius is not observable from these rays"
        Hn_inv = np.linalg.inv(Hn)
        vif = float(Hn_inv[4, 4])
        if vif > vif_max:
            return None, None, (
                f"the radius is ill-conditioned (variance inflation {vif:.3g} > {vif_max:.3g}): "
                "the pipe is near parallel to the baseline, or one viewpoint"
            )  # fmt: skip
        step = -(Hn_inv @ (J.T @ (e * omega) / d)) / d
        p = p + B @ step[:2]
        u = (u + B @ step[2:4]) / np.linalg.norm(u + B @ step[2:4])
        r += float(step[4])
        if np.linalg.norm(step) < 1e-12:
            break
    return r, float(np.sqrt(Hn_inv[4, 4] / H[4, 4])), "ok"
