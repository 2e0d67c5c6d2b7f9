"""A line's own noise (pose.plane_noise), its plane normal's, and the covariances built on them.

Expectations from first principles: Monte Carlo of least-squares line fits to noisy points
(numpy's polyfit, not the module), finite differences of every Jacobian.
"""

from __future__ import annotations

import numpy as np
import pytest

from pipevision.vision.edges.types import Line2D
from pipevision.vision.pose.cylinder import fit_axis, isotropic_shapes, tangent_planes
from pipevision.vision.pose.observable import observable_covariance
from pipevision.vision.pose.plane_noise import (
    line_covariance,
    line_noise,
    normal_jacobian,
    plane_normal_cov,
)
from pipevision.vision.pose.radius_nuisance import (
    radius_sigma_of,
    refit_from,
    with_radius_uncertainty,
)

K = np.array([[640.0, 0.0, 330.0], [0.0, 642.0, 238.0], [0.0, 0.0, 1.0]])


def _fit(pts: np.ndarray) -> np.ndarray:
    """Total least-squares line (a, b, c), a^2 + b^2 = 1, of (n, 2) points."""
    c = pts.mean(axis=0)
    m = np.linalg.svd(pts - c)[2][-1]
    return np.append(m, -m @ c)


def _line2d(pts: np.ndarray) -> Line2D:
    ln = _fit(pts)
    r = pts @ ln[:2] + ln[2]
    ends = pts[[0, -1]] - (pts[[0, -1]] @ ln[:2] + ln[2])[:, None] * ln[:2]
    return Line2D(ln, ends, len(pts), float(np.sqrt(np.mean(r**2))), 40.0, pts)


def test_line_noise_matches_monte_carlo_of_a_least_squares_fit():
    """Independent samples (4 px apart): the offset at the centroid and the angle have the
    sigmas of a least-squares fit; the scale is the noise's."""
    rng = np.random.default_rng(0)
    sigma, t = 0.15, np.arange(0.0, 240.0, 4.0)
    m, x0 = np.array([0.6, 0.8]), np.array([200.0, 150.0])
    along = np.array([-m[1], m[0]])
    offs, angs, scales, pred = [], [], [], []
    for _ in range(400):
        pts = x0 + t[:, None] * along + rng.normal(scale=sigma, size=len(t))[:, None] * m
        ln = _line2d(pts)
        nz = line_noise(ln, corr_px=1.0)
        if ln.line[:2] @ m < 0:
            ln = Line2D(-ln.line, ln.endpoints, ln.n_points, ln.rms_px, ln.contrast, ln.points)
        offs.append(ln.line[:2] @ nz.centroid + ln.line[2] - (m @ nz.centroid - m @ x0))
        angs.append(np.arctan2(ln.line[1], ln.line[0]) - np.arctan2(m[1], m[0]))
        scales.append(nz.sigma_px)
        pred.append((nz.sigma_offset_px, nz.sigma_angle_rad))
    assert np.median(scales) == pytest.approx(sigma, rel=0.1)
    p_off, p_ang = np.sqrt(np.mean(np.square(pred), axis=0))
    assert np.std(offs) == pytest.approx(sigma / np.sqrt(len(t)), rel=0.15)
    assert p_off == pytest.approx(np.std(offs), rel=0.15)
    assert p_ang == pytest.approx(np.std(angs), rel=0.15)


def test_correlated_samples_count_once_per_correlation_length():
    pts = np.column_stack([np.arange(0.0, 100.0, 0.5), np.full(200, 50.0)])
    pts[:, 1] += np.random.default_rng(1).normal(scale=0.1, size=200)
    ln = _line2d(pts)
    assert line_noise(ln, corr_px=0.1).n_eff == 200
    assert line_noise(ln, corr_px=5.0).n_eff == pytest.approx(1 + 100 / 5, rel=0.05)
    # the blur sets the correlation length when longer: sqrt(2 pi) sigma_b
    assert line_noise(ln, corr_px=0.1, blur_sigma_px=2.0).n_eff == pytest.approx(
        1 + 100 / (np.sqrt(2 * np.pi) * 2.0), rel=0.05
    )
    # the bias does not average down with n
    b = line_noise(ln, corr_px=0.1, bias_factor=1.0)
    assert b.sigma_offset_px > b.sigma_px * 0.99


def test_normal_jacobian_matches_finite_differences():
    rng = np.random.default_rng(2)
    for _ in range(10):
        ln = np.append(rng.normal(size=2), rng.uniform(-300, 300))
        ln /= np.hypot(*ln[:2])
        J = normal_jacobian(ln, K)
        Jn = np.zeros((3, 3))
        for i in range(3):
            h = np.zeros(3)
            h[i] = 1e-6 * (1.0 if i < 2 else 100.0)

            def n_of(line):
                v = K.T @ line
                return v / np.linalg.norm(v)

            Jn[:, i] = (n_of(ln + h) - n_of(ln - h)) / (2 * h[i])
        np.testing.assert_allclose(J, Jn, rtol=1e-5, atol=1e-9)


def test_line_covariance_jacobians_match_finite_differences():
    """The offset and turn directions of the line's covariance, against moving the line."""
    ln = np.array([0.6, 0.8, -250.0])
    ln2 = _line2d(np.column_stack([np.linspace(100, 300, 50), np.zeros(50)]) @ np.eye(2))
    nz = line_noise(ln2)
    nz = type(nz)(1.0, 50, 50.0, np.array([120.0, 90.0]), 1.0, 0.0)
    C = line_covariance(ln, nz)  # offset only: along (0, 0, -1)
    np.testing.assert_allclose(C, np.diag([0.0, 0.0, 1.0]), atol=1e-12)
    nz = type(nz)(1.0, 50, 50.0, np.array([120.0, 90.0]), 0.0, 1e-3)
    C = line_covariance(ln, nz)
    phi = 1e-6  # turn the line by phi about the centroid, by hand
    m = np.array([np.cos(np.arctan2(0.8, 0.6) + phi), np.sin(np.arctan2(0.8, 0.6) + phi)])
    xc = nz.centroid - (ln[:2] @ nz.centroid + ln[2]) * ln[:2]
    dl = (np.append(m, -m @ xc) - np.append(ln[:2], -ln[:2] @ xc)) / phi
    np.testing.assert_allclose(C, 1e-6 * np.outer(dl, dl), rtol=1e-4, atol=1e-12)


def test_plane_normal_cov_matches_monte_carlo():
    rng = np.random.default_rng(3)
    ln = np.array([0.6, 0.8, -250.0])
    nz = type(line_noise(_line2d(np.array([[0.0, 0.0], [1.0, 0.1], [2.0, 0.0]]))))(
        0.2, 60, 60.0, np.array([200.0, 162.5]), 0.03, 4e-4
    )
    R = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    C = plane_normal_cov(ln, K, nz, R)
    L = np.linalg.cholesky(line_covariance(ln, nz) + 1e-18 * np.eye(3))
    n0 = R @ (K.T @ ln) / np.linalg.norm(K.T @ ln)
    dn = []
    for _ in range(4000):
        l2 = ln + L @ rng.normal(size=3)
        n = R @ (K.T @ l2) / np.linalg.norm(K.T @ l2)
        dn.append(n - n0)
    np.testing.assert_allclose(np.cov(np.array(dn).T), C, rtol=0.1, atol=0.05 * np.abs(C).max())
    assert abs(n0 @ C @ n0) < 1e-6 * np.trace(C)


def test_fit_axis_with_isotropic_normal_covs_is_the_sigma_rad_fit():
    rng = np.random.default_rng(4)
    p, u = np.array([0.1, 0.2, 1.8]), np.array([0.8, 0.1, 0.3])
    u /= np.linalg.norm(u)
    c_r = np.array([0.12, 0.0, 0.0])
    planes = np.vstack([tangent_planes(p, u, 0.05, np.zeros(3)), tangent_planes(p, u, 0.05, c_r)])
    planes[:, :3] += rng.normal(scale=1e-4, size=(4, 3))
    C = np.array([np.zeros(3), np.zeros(3), c_r, c_r])
    a = fit_axis(planes, 0.05, centres=C, sigma_rad=3e-4)
    N = planes[:, :3] / np.linalg.norm(planes[:, :3], axis=1, keepdims=True)
    b = fit_axis(planes, 0.05, centres=C, normal_covs=(3e-4) ** 2 * isotropic_shapes(N))
    assert a is not None and b is not None
    np.testing.assert_allclose(b.point, a.point, atol=1e-12)
    np.testing.assert_allclose(b.cov, a.cov, rtol=1e-8, atol=1e-18)


def test_radius_nuisance_adds_the_fits_radius_derivative():
    p, u = np.array([0.1, 0.2, 1.8]), np.array([0.8, 0.1, 0.3])
    u /= np.linalg.norm(u)
    c_r = np.array([0.12, 0.0, 0.0])
    planes = np.vstack([tangent_planes(p, u, 0.05, np.zeros(3)), tangent_planes(p, u, 0.05, c_r)])
    C = np.array([np.zeros(3), np.zeros(3), c_r, c_r])

    def fit(r):
        return fit_axis(planes, r, centres=C, sigma_rad=1e-4, refit_radius=False)

    axis = fit(0.05)
    N = planes[:, :3] / np.linalg.norm(planes[:, :3], axis=1, keepdims=True)
    out = with_radius_uncertainty(
        axis, refit_from(axis, planes, C, 1e-8 * isotropic_shapes(N)), 1e-3
    )
    a, b = fit(0.05 + 1e-6), fit(0.05 - 1e-6)
    g = np.concatenate([a.point - b.point, a.direction - b.direction]) / 2e-6
    np.testing.assert_allclose(out.cov - axis.cov, 1e-6 * np.outer(g, g), rtol=1e-3, atol=1e-15)
    # a larger radius puts the axis farther along the line of sight
    assert g[:3] @ (p / np.linalg.norm(p)) > 0
    assert radius_sigma_of(axis, 1e-3, 1e-5) == 1e-3  # no free-radius fit: the default
    from dataclasses import replace

    seen = replace(axis, radius_fit=0.05 + 5e-4, radius_sigma=1e-4)
    assert radius_sigma_of(seen, 1e-3, 1e-5) == pytest.approx(np.sqrt(25e-8 - 1e-8))
    vague = replace(axis, radius_fit=0.05 + 5e-4, radius_sigma=2e-3)  # less certain than 1 mm
    assert radius_sigma_of(vague, 1e-3, 1e-5) == 1e-3


def test_observable_covariance_convention():
    """Basis rows orthonormal, orthogonal to the direction, b1 x b2 = d; order as documented."""
    d = np.array([0.3, -0.4, 0.866])
    d /= np.linalg.norm(d)
    rng = np.random.default_rng(5)
    A = rng.normal(size=(6, 6))
    cov = A @ A.T
    B, C5 = observable_covariance(d, cov, True)
    np.testing.assert_allclose(B @ B.T, np.eye(2), atol=1e-12)
    np.testing.assert_allclose(B @ d, 0, atol=1e-12)
    np.testing.assert_allclose(np.cross(B[0], B[1]), d, atol=1e-12)
    assert C5[0, 0] == pytest.approx(B[0] @ cov[:3, :3] @ B[0])
    assert C5[3, 3] == pytest.approx(B[1] @ cov[3:, 3:] @ B[1])
    assert C5[4, 4] == pytest.approx(d @ cov[:3, :3] @ d)
    assert C5[0, 2] == pytest.approx(B[0] @ cov[:3, 3:] @ B[0])
    _, C4 = observable_covariance(d, cov, False)
    np.testing.assert_allclose(C4, C5[:4, :4])


def test_compiled_noise_equals_its_numpy_algebra():
    """`line_noise`'s compiled sums and `plane_normal_cov`'s compiled 3x3 algebra equal the
    same quantities written in numpy (median, variance, G C_l G^T with `normal_jacobian` and
    `line_covariance`), for seeded random lines, intrinsics and camera rotations."""
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(7)
    for trial in range(20):
        n = int(rng.integers(5, 80))
        pts = rng.uniform(0, 600, 2) + np.outer(np.arange(n), rng.normal(size=2) * 3)
        pts += rng.normal(scale=0.3, size=(n, 2))
        ln = _line2d(pts)
        scale = rng.uniform(0.5, 3.0)  # an unnormalised line must give the same noise
        ln = Line2D(ln.line * scale, ln.endpoints, ln.n_points, ln.rms_px, 25.0, ln.points)
        nz = line_noise(ln, corr_px=1.5, bias_factor=0.3, tilt_bias_factor=0.2)
        m = ln.line[:2] / np.hypot(*ln.line[:2])
        r = np.abs(pts @ ln.line[:2] + ln.line[2]) / np.hypot(*ln.line[:2])
        s = max(1.4826 * np.median(r) * np.sqrt(n / (n - 2)), 1 / np.sqrt(12) / 25.0)
        assert nz.sigma_px == pytest.approx(s, rel=1e-12)
        c = pts.mean(axis=0)
        assert nz.centroid == pytest.approx(c - (m @ c + ln.line[2] / np.hypot(*ln.line[:2])) * m)
        Kr = K.copy()
        Kr[0, 0], Kr[1, 1] = rng.uniform(300, 1500, 2)
        R = Rotation.from_rotvec(rng.normal(scale=0.3, size=3)).as_matrix() if trial % 2 else None
        G = normal_jacobian(ln.line, Kr)
        G = G if R is None else R @ G
        expected = G @ line_covariance(ln.line, nz) @ G.T
        got = plane_normal_cov(ln.line, Kr, nz, R)
        assert np.allclose(got, expected, rtol=1e-10, atol=1e-18)
        assert np.array_equal(got, got.T)


def test_line_plane_cov_is_plane_normal_cov_of_line_noise():
    """The tracked frames' one compiled call equals the two documented steps, for lines with
    their kept points and without them (the RMS and extent path), left and right camera."""
    from scipy.spatial.transform import Rotation

    from pipevision.vision.pose.plane_noise import line_plane_cov, noise_params

    rng = np.random.default_rng(11)
    for trial in range(20):
        n = int(rng.integers(5, 60))
        pts = rng.uniform(0, 600, 2) + np.outer(np.arange(n), rng.normal(size=2) * 3)
        ln = _line2d(pts + rng.normal(scale=0.4, size=(n, 2)))
        if trial % 3 == 0:  # a terminal: no points kept
            ln = Line2D(ln.line, ln.endpoints, ln.n_points, ln.rms_px, 12.0, None)
        kw = dict(corr_px=rng.uniform(1, 4), floor_px=0.02, bias_factor=1.1, tilt_bias_factor=0.35)
        R = Rotation.from_rotvec(rng.normal(scale=0.2, size=3)).as_matrix() if trial % 2 else None
        expected = plane_normal_cov(ln.line, K, line_noise(ln, **kw), R)
        got = line_plane_cov(ln, K, noise_params(**kw), R)
        assert np.allclose(got, expected, rtol=1e-12, atol=1e-20), trial


def test_a_measured_bias_beyond_its_prediction_replaces_the_bias_scale():
    """`bias_scale_px` (the limbs' common bias of the free-radius fit): below twice the bias
    terms' prediction (2 bias_factor s) nothing changes; beyond it, it is their scale."""
    rng = np.random.default_rng(4)
    n = 60
    pts = np.column_stack([np.arange(n) * 4.0, 200.0 + 0.05 * np.arange(n)])
    ln = _line2d(pts + np.column_stack([np.zeros(n), rng.normal(scale=0.1, size=n)]))
    kw = dict(corr_px=2.0, bias_factor=1.1, tilt_bias_factor=0.35)
    base = line_noise(ln, **kw)
    s = base.sigma_px
    same = line_noise(ln, **kw, bias_scale_px=2.1 * s)  # within its prediction
    assert (same.sigma_offset_px, same.sigma_angle_rad) == (
        base.sigma_offset_px,
        base.sigma_angle_rad,
    )
    b = 3.0 * s
    big = line_noise(ln, **kw, bias_scale_px=b)
    t = ln.points @ np.array([-ln.line[1], ln.line[0]])
    span = float(np.sqrt(12.0 * np.var(t)))  # the extent of uniform samples of that spread
    var_off = base.sigma_offset_px**2 - (1.1 * s) ** 2 + (1.1 * b) ** 2
    assert big.sigma_offset_px == pytest.approx(np.sqrt(var_off), rel=1e-9)
    var_ang = base.sigma_angle_rad**2 - (0.7 * s / span) ** 2 + (0.7 * b / span) ** 2
    assert big.sigma_angle_rad == pytest.approx(np.sqrt(var_ang), rel=1e-9)


def test_covariance_at_keeps_the_estimate_and_takes_the_new_noise():
    from pipevision.vision.pose.radius_nuisance import covariance_at

    p, u = np.array([0.1, 0.2, 1.8]), np.array([0.8, 0.1, 0.3])
    u /= np.linalg.norm(u)
    c_r = np.array([0.12, 0.0, 0.0])
    planes = np.vstack([tangent_planes(p, u, 0.05, np.zeros(3)), tangent_planes(p, u, 0.05, c_r)])
    planes[:, 3] += np.array([1e-4, -2e-4, 0.5e-4, 1e-4])  # the planes disagree a little
    C = np.array([np.zeros(3), np.zeros(3), c_r, c_r])
    N = planes[:, :3] / np.linalg.norm(planes[:, :3], axis=1, keepdims=True)
    S = 1e-8 * isotropic_shapes(N)
    axis = fit_axis(planes, 0.05, centres=C, normal_covs=S, refit_radius=False)
    same = covariance_at(axis, planes, C, S)
    np.testing.assert_allclose(same.cov, axis.cov, rtol=1e-6, atol=1e-18)
    assert same.chi2 == pytest.approx(axis.chi2, rel=1e-6)
    wider = covariance_at(axis, planes, C, 4.0 * S)
    np.testing.assert_allclose(wider.cov, 4.0 * axis.cov, rtol=1e-6, atol=1e-18)
    assert wider.chi2 == pytest.approx(axis.chi2 / 4.0, rel=1e-6)
    np.testing.assert_array_equal(wider.point, axis.point)
