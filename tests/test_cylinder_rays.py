"""The axis fitted to tangent rays that share no centre (cameras behind flat ports)."""

from __future__ import annotations

import numpy as np
import pytest

from pipevision.vision.pose.axis_basis import perpendicular_basis
from pipevision.vision.pose.cylinder import tangent_planes
from pipevision.vision.pose.cylinder_rays import fit_axis_to_rays, ray_axis_distance

R = 0.05


def _axis(rng):
    u = np.array([1.0, rng.uniform(-0.3, 0.3), rng.uniform(-0.3, 0.3)])
    p = np.array([rng.uniform(-0.2, 0.2), rng.uniform(-0.1, 0.3), rng.uniform(1.2, 2.5)])
    return p, u / np.linalg.norm(u)


def tangent_rays(p, u, centre, n, rng, spread_m=0.01, radius=R):
    """n rays from origins scattered about `centre`, each tangent to the cylinder (r = radius).

    From an origin o, each tangent plane touches the cylinder along a generator line; the ray
    from o to a point of that line lies in the plane, so it touches the cylinder there.
    """
    Org, D = [], []
    for i in range(n):
        o = centre + rng.uniform(-spread_m, spread_m, 3)
        plane = tangent_planes(p, u, radius, o)[i % 2]
        foot = p - (plane[:3] @ p + plane[3] - radius) * plane[:3] - radius * plane[:3]
        g = foot + rng.uniform(-0.4, 0.4) * u
        Org.append(o)
        D.append((g - o) / np.linalg.norm(g - o))
    return np.array(Org), np.array(D)


def _stereo_rays(rng, p, u, n=40, radius=R):
    Ol, Dl = tangent_rays(p, u, np.array([0.0, 0.0, 0.04]), n, rng, radius=radius)
    Or, Dr = tangent_rays(p, u, np.array([0.28, 0.0, 0.04]), n, rng, radius=radius)
    return np.vstack([Ol, Or]), np.vstack([Dl, Dr]), np.repeat([0, 1], n)


def test_tangent_rays_are_at_the_radius():
    rng = np.random.default_rng(0)
    p, u = _axis(rng)
    Org, D = tangent_rays(p, u, np.zeros(3), 20, rng)
    # independent check: closest approach of two lines by least squares
    for o, d in zip(Org, D, strict=True):
        A = np.column_stack([d, -u])
        s, t = np.linalg.lstsq(A, p - o, rcond=None)[0]
        assert abs(np.linalg.norm(o + s * d - (p + t * u)) - R) < 1e-12
    dist, _, _ = ray_axis_distance(Org, D, p, u)
    np.testing.assert_allclose(np.abs(dist), R, atol=1e-12)


def test_gradients_match_finite_differences():
    rng = np.random.default_rng(1)
    p, u = _axis(rng)
    Org, D = tangent_rays(p, u, np.zeros(3), 10, rng)
    q, v = p + rng.normal(0, 0.01, 3), u + rng.normal(0, 0.02, 3)
    v /= np.linalg.norm(v)
    _, gp, gu = ray_axis_distance(Org, D, q, v)
    h = 1e-7
    for j in range(3):
        e = np.zeros(3)
        e[j] = h
        fd_p = (
            (ray_axis_distance(Org, D, q + e, v)[0] - ray_axis_distance(Org, D, q - e, v)[0])
            / 2
            / h
        )
        fd_u = (
            (ray_axis_distance(Org, D, q, v + e)[0] - ray_axis_distance(Org, D, q, v - e)[0])
            / 2
            / h
        )
        np.testing.assert_allclose(gp[:, j], fd_p, atol=1e-6)
        # only the part orthogonal to v matters (|u| is held at 1); compare along the basis
        np.testing.assert_allclose((gu @ np.eye(3)[j]), fd_u, atol=1e-5)


@pytest.mark.parametrize("seed", range(5))
def test_exact_rays_give_the_exact_axis(seed):
    rng = np.random.default_rng(seed)
    p, u = _axis(rng)
    Org, D, cams = _stereo_rays(rng, p, u)
    start_p = p + rng.normal(0, 0.01, 3)
    start_u = u + rng.normal(0, 0.03, 3)
    ax = fit_axis_to_rays(Org, D, R, start_p, start_u, cameras=cams)
    assert ax is not None and ax.cameras_used == "both" and ax.n_planes == len(Org)
    assert abs(abs(ax.direction @ u) - 1) < 1e-12
    w = p - ax.point
    assert np.linalg.norm(w - (w @ ax.direction) * ax.direction) < 1e-9
    assert np.abs(ax.residuals).max() < 1e-9
    assert ax.radius_note == "ok" and abs(ax.radius_fit - R) < 1e-8
    assert abs(ax.point @ ax.direction) < 1e-9  # closest to the reference (origin)


def test_huber_resists_outlier_rays():
    rng = np.random.default_rng(5)
    p, u = _axis(rng)
    Org, D, cams = _stereo_rays(rng, p, u)
    D = D + rng.normal(0, 2e-4, D.shape)  # 0.2 mrad: ~0.25 px of edge noise
    bad = rng.choice(len(D), 6, replace=False)
    D[bad] += rng.normal(0, 0.02, (6, 3))  # 20 mrad: off by ~25 px
    plain = fit_axis_to_rays(Org, D, R, p, u, cameras=cams, robust="none", sigma_rad=2e-4)
    robust = fit_axis_to_rays(Org, D, R, p, u, cameras=cams, sigma_rad=2e-4)

    def miss(ax):
        w = p - ax.point
        return np.linalg.norm(w - (w @ ax.direction) * ax.direction)

    assert miss(robust) < 0.5 * miss(plain)
    assert np.sum(robust.weights[bad] < 0.6) >= 4  # (a push along a ray changes nothing)


def test_covariance_matches_the_spread_over_noise_draws():
    rng = np.random.default_rng(9)
    p, u = _axis(rng)
    Org, D, cams = _stereo_rays(rng, p, u, n=30)
    sigma = 5e-4
    ax0 = fit_axis_to_rays(Org, D, R, p, u, cameras=cams, sigma_rad=sigma, robust="none")
    pts = []
    for _ in range(150):
        # sigma in each direction across the ray: the one across the tangent plane counts
        Dn = D + rng.normal(0, sigma, D.shape)
        ax = fit_axis_to_rays(Org, Dn, R, p, u, cameras=cams, sigma_rad=sigma, robust="none")
        pts.append(ax.point_at(ax0.point)[0])
    B = perpendicular_basis(ax0.direction)  # the point slides freely along the axis
    spread = (np.array(pts) @ B).std(axis=0)
    predicted = np.sqrt(np.diag(B.T @ ax0.cov_point @ B))
    ratio = spread / predicted
    assert np.all((ratio > 0.75) & (ratio < 1.3)), ratio


def test_bad_input_is_refused():
    with pytest.raises(ValueError, match="k >= 4"):
        fit_axis_to_rays(np.zeros((3, 3)), np.ones((3, 3)), R, np.zeros(3), [1, 0, 0])
    with pytest.raises(ValueError, match="robust"):
        fit_axis_to_rays(np.zeros((5, 3)), np.ones((5, 3)), R, np.zeros(3), [1, 0, 0], robust="x")


def _axis_miss(ax, p):
    w = p - ax.point
    return float(np.linalg.norm(w - (w @ ax.direction) * ax.direction))


def test_radius_prior_lets_stereo_undo_a_common_edge_bias():
    """Edges 0.3 mm inside both silhouettes: a fixed radius moves the axis ~1 cm in depth."""
    rng = np.random.default_rng(8)
    p = np.array([0.1, 0.05, 2.6])
    u = np.array([1.0, 0.08, -0.06]) / np.linalg.norm([1.0, 0.08, -0.06])
    Org, D, cams = _stereo_rays(rng, p, u, n=100, radius=R - 3e-4)
    fixed = fit_axis_to_rays(Org, D, R, p, u, cameras=cams, sigma_rad=2.6e-4)
    prior = fit_axis_to_rays(Org, D, R, p, u, cameras=cams, sigma_rad=2.6e-4, radius_sigma=5e-4)
    assert fixed is not None and prior is not None
    assert fixed.radius == R and _axis_miss(fixed, p) > 0.008
    # the prior pulls r a little towards R (0.5 mm sigma against the rays' evidence)
    assert R - 3e-4 < prior.radius < R - 2e-4 and _axis_miss(prior, p) < 0.3 * _axis_miss(fixed, p)
    assert prior.method == "rays, radius prior, huber" and fixed.method.startswith("rays, known")
    # the covariance grows by the radius' share of the depth uncertainty
    assert np.trace(prior.cov[:3, :3]) > np.trace(fixed.cov[:3, :3])
    # exact rays of the true radius: the prior does not move anything
    Org, D, cams = _stereo_rays(rng, p, u, n=40)
    exact = fit_axis_to_rays(Org, D, R, p, u, cameras=cams, radius_sigma=5e-4)
    assert exact is not None and abs(exact.radius - R) < 1e-9 and _axis_miss(exact, p) < 1e-8


def test_radius_prior_needs_both_cameras_and_a_positive_sigma():
    rng = np.random.default_rng(9)
    p, u = _axis(rng)
    Org, D = tangent_rays(p, u, np.zeros(3), 60, rng, radius=R - 3e-4)
    mono = fit_axis_to_rays(Org, D, R, p, u, sigma_rad=2.6e-4, radius_sigma=5e-4)
    assert mono is not None and mono.radius == R and mono.cameras_used == "left"
    with pytest.raises(ValueError, match="radius_sigma must be > 0"):
        fit_axis_to_rays(Org, D, R, p, u, radius_sigma=0.0)


def test_covariance_of_correlated_line_noise_matches_the_spread():
    """Each 'line' (camera x limb) of rays turned together by a common offset and tilt (the
    edges' bias, which does not average down): the sandwich covariance (`noise`) follows the
    spread over draws; the independent per-ray sigma is far too small for it."""
    rng = np.random.default_rng(12)
    p, u = _axis(rng)
    n = 30
    Org, D, cams = _stereo_rays(rng, p, u, n=n)
    group = 2 * cams + np.tile(np.arange(n) % 2, 2)  # the rays of one limb of one camera
    plane_n = np.array([tangent_planes(p, u, R, o)[i % 2][:3] for i, o in enumerate(Org)])
    step = plane_n - np.sum(plane_n * D, axis=1)[:, None] * D  # across the ray, in its plane
    step = 1e-3 * step / np.linalg.norm(step, axis=1)[:, None]  # "1 px": 1 mrad
    t = ((Org + D) @ u) - np.array([((Org + D) @ u)[group == g].mean() for g in group])
    sig_off, sig_tilt = 0.3, 0.5  # [px] and [px per m along the axis]
    F = np.zeros((len(D), 8))
    F[np.arange(len(D)), 2 * group] = sig_off
    F[np.arange(len(D)), 2 * group + 1] = sig_tilt * t
    sigma = 1e-4
    kw = dict(cameras=cams, sigma_rad=sigma, robust="none")
    ax0 = fit_axis_to_rays(Org, D, R, p, u, noise=(Org, D + step, F), **kw)
    plain = fit_axis_to_rays(Org, D, R, p, u, **kw)
    assert ax0 is not None and plain is not None
    pts, dirs = [], []
    for _ in range(150):
        Dn = D + (F @ rng.normal(0, 1, F.shape[1]))[:, None] * step
        ax = fit_axis_to_rays(Org, Dn, R, p, u, **kw)
        pts.append(ax.point_at(ax0.point)[0])
        dirs.append(ax.direction * np.sign(ax.direction @ ax0.direction))
    B = perpendicular_basis(ax0.direction)
    for got, C in ((np.array(pts), ax0.cov[:3, :3]), (np.array(dirs), ax0.cov[3:, 3:])):
        ratio = (got @ B).std(axis=0) / np.sqrt(np.diag(B.T @ C @ B))
        assert np.all((ratio > 0.75) & (ratio < 1.3)), ratio
    assert np.trace(plain.cov[:3, :3]) < 0.2 * np.trace(ax0.cov[:3, :3])
    with pytest.raises(ValueError, match="noise"):
        fit_axis_to_rays(Org, D, R, p, u, noise=(Org[:3], D, F), **kw)
