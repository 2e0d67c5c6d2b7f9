"""The axis fit's compiled set-up and covariance, and the radius term's, against their numpy.

`axis_kernel.fitted_axis` replaced numpy's closed-form start (eigh, lstsq), inv, einsum,
`axis_covariance` and `canonical_direction` around `refine_axis`, and
`radius_nuisance._plus_radius_term` the forward difference's outer product: both must give
those formulas' numbers to the last bit (the pipeline's outputs stayed those of the numpy code).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from pipevision.vision.pose.axis_basis import (
    axis_covariance,
    canonical_direction,
    perpendicular_basis,
)
from pipevision.vision.pose.axis_kernel import fitted_axis, refine_axis
from pipevision.vision.pose.cylinder import fit_axis, isotropic_shapes, tangent_planes
from pipevision.vision.pose.radius_nuisance import refit_from, with_radius_uncertainty

R_PIPE = 0.05


def _numpy_fit(N, dd, C, w, radius, sigma, ref, huber, huber_k, max_iter, S):
    """fit_axis' arithmetic as it was written in numpy around the compiled refinement."""
    lam, V = np.linalg.eigh((N * w[:, None]).T @ N)
    u = V[:, 0]
    B = perpendicular_basis(u)
    A = N @ B
    sw = np.sqrt(w)
    y = np.linalg.lstsq(A * sw[:, None], (radius - dd - N @ ref) * sw, rcond=None)[0]
    p = ref + B @ y
    args = (radius, sigma, ref, p, np.ascontiguousarray(u), huber, huber_k, max_iter, S)
    p, u, omega, e, H = refine_axis(N, dd, C, w, *args)
    chi2 = float(np.einsum("ki,ki,k->", e, e, omega))
    cov = axis_covariance(np.linalg.inv(H), p, u, perpendicular_basis(u), ref)
    d, cov = canonical_direction(u, cov)
    return p, u, omega, chi2, 0.5 * (cov + cov.T), d, N @ p + dd - radius, N @ d


def _planes(rng, k):
    """k noisy tangent planes of a random cylinder seen from k // 2 + 1 viewpoints."""
    while True:
        p = np.array([*rng.uniform(-0.4, 0.4, 2), rng.uniform(0.8, 3.5)])
        u = rng.normal(size=3)
        u /= np.linalg.norm(u)
        if np.linalg.norm(p - (p @ u) * u) > 0.4:
            break
    rows, centres = [], []
    for i in range(k):
        c = np.zeros(3) if i < 2 else np.array([0.1 * (i // 2) + 0.1, *rng.normal(0, 0.01, 2)])
        pl = tangent_planes(p, u, R_PIPE, c)[i % 2]
        n = Rotation.from_rotvec(rng.normal(scale=2e-3, size=3)).as_matrix() @ pl[:3]
        rows.append(np.append(n, -n @ c))
        centres.append(c)
    return np.array(rows), np.array(centres)


def _shapes(rng, N):
    """(k, 3, 3) random rank-2 normal covariances orthogonal to each normal [rad^2]."""
    S = []
    for n in N:
        P = np.eye(3) - np.outer(n, n)
        M = rng.normal(size=(3, 3)) * 1e-3
        S.append(P @ (M @ M.T) @ P)
    return np.ascontiguousarray(S)


@pytest.mark.parametrize("seed", range(8))
def test_fitted_axis_is_the_numpy_set_up_and_covariance(seed):
    """Two to five planes, isotropic or own normal covariances, Huber or least squares, an
    outlier, random weights and reference point: every output equal to the last bit."""
    rng = np.random.default_rng(seed)
    k = (2, 3, 4, 4, 5)[seed % 5]
    planes, C = _planes(rng, k)
    if k > 2:
        planes[seed % k, 3] += 0.02  # an outlier: Huber weights below 1
    N, dd = np.ascontiguousarray(planes[:, :3]), np.ascontiguousarray(planes[:, 3])
    w = np.ones(k) if seed % 2 else rng.uniform(0.5, 2.0, k)
    ref = np.zeros(3) if seed % 3 else rng.normal(scale=0.3, size=3)
    S, sigma = (np.ascontiguousarray(isotropic_shapes(N)), 1e-3) if seed < 4 else (
        _shapes(rng, N), 1.0)  # fmt: skip
    args = (N, dd, C, w, R_PIPE, sigma, ref, seed != 5, 2.0, 20, S)
    ok, *got = fitted_axis(*args, 1e-9)
    assert ok
    for name, a, b in zip(("p", "u", "omega", "chi2", "cov", "d", "off", "tilt"), got,
                          _numpy_fit(*args), strict=True):  # fmt: skip
        assert np.array_equal(a, b), name


def test_fitted_axis_parallel_normals_are_not_ok():
    N = np.ascontiguousarray(np.tile([0.0, 0.0, 1.0], (3, 1)))
    args = (N, np.array([-1.0, -1.1, -1.2]), np.zeros((3, 3)), np.ones(3), R_PIPE, 1e-3)
    ok, *_ = fitted_axis(*args, np.zeros(3), True, 2.0, 20, isotropic_shapes(N), 1e-9)
    assert not ok


def test_radius_term_is_the_numpy_outer_product():
    """with_radius_uncertainty's compiled term: cov scale + sigma^2 g g^T, symmetrised, g the
    forward difference of the refit (its direction turned to the fit's), as numpy wrote it."""
    rng = np.random.default_rng(4)
    for trial in range(10):
        planes, C = _planes(rng, 4)
        N = planes[:, :3]
        covs = _shapes(rng, N)
        axis = fit_axis(planes, R_PIPE, centres=C, normal_covs=covs, refit_radius=False)
        assert axis is not None
        refit = refit_from(axis, planes, C, covs)
        sigma, scale, step = rng.uniform(1e-4, 3e-3), (1.0, rng.uniform(1.0, 4.0))[trial % 2], 1e-5
        got = with_radius_uncertainty(axis, refit, sigma, step, cov_scale=scale)
        plus = refit(axis.radius + step)
        assert plus is not None
        p_plus, d_plus = plus
        d_plus = d_plus if d_plus @ axis.direction >= 0 else -d_plus
        g = np.concatenate([p_plus - axis.point, d_plus - axis.direction]) / step
        cov = axis.cov * scale + sigma**2 * np.outer(g, g)
        assert np.array_equal(got.cov, 0.5 * (cov + cov.T)), trial
        assert got.point is axis.point and got.chi2 == axis.chi2
    # no radius error: the axis, its covariance only scaled
    assert with_radius_uncertainty(axis, refit, 0.0) is axis
    assert np.array_equal(
        with_radius_uncertainty(axis, refit, 0.0, cov_scale=2.0).cov, axis.cov * 2
    )
