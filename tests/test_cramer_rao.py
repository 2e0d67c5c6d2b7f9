"""The Cramér-Rao bound on the axis and end (pose.cramer_rao) against first principles.

The edge formula against the Fisher information summed over sampled pixels; the axis bound
against a Monte Carlo of the ideal estimator: least-squares lines through noisy edge points
(one per pixel of the visible limbs), their planes, and the known-radius fit.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import norm

from pipevision.transforms import invert_T, make_T
from pipevision.vision.pose.axis_basis import perpendicular_basis
from pipevision.vision.pose.cramer_rao import (
    EdgeLine,
    axis_bound,
    edge_noise,
    edge_variance_px2,
)
from pipevision.vision.pose.cylinder import fit_axis, plane_from_line
from pipevision.vision.pose.pipe_frame import terminal_plane
from pipevision.vision.pose.true_lines import axis_in_camera, true_limb_lines

K = np.array([[640.0, 0.0, 320.0], [0.0, 640.0, 240.0], [0.0, 0.0, 1.0]])
T_CAM_RIGHT = make_T(np.eye(3), [0.12, 0.0, 0.0])
R_PIPE = 0.05


def test_edge_variance_is_the_inverse_fisher_information_of_the_pixels():
    """Sum over pixels of (dI/dx0)^2 / sigma_n^2 for I = A Phi((x - x0) / sigma_b)."""
    for blur, snr in ((0.8, 10.0), (1.5, 25.0), (3.0, 5.0)):
        x = np.arange(-50, 51) + 0.37  # pixel centres, the edge between them
        info = np.sum((snr * norm.pdf(x / blur) / blur) ** 2)
        assert edge_variance_px2(snr, blur) == pytest.approx(1.0 / info, rel=0.02)


def _edges(p, u, snr, blur):
    """The four true limb edges of a cylinder in a stereo pair, visible over +-0.4 m of p."""
    out = []
    for T_cam_x in (np.eye(4), T_CAM_RIGHT):
        T_x_cam = invert_T(T_cam_x)
        px, ux = axis_in_camera(T_x_cam, p, u)
        ends = np.array([px - 0.4 * ux, px + 0.4 * ux])
        ends_px = (ends @ K.T)[:, :2] / (ends @ K.T)[:, 2:]
        for line in true_limb_lines(K, px, ux, R_PIPE):
            m = line[:2]
            foot = ends_px - (ends_px @ m + line[2])[:, None] * m
            mid, L = foot.mean(axis=0), float(np.linalg.norm(foot[1] - foot[0]))
            out.append(EdgeLine(line, mid, L, snr, blur, K, T_cam_x))
    return out


def _noisy_line(edge: EdgeLine, rng: np.random.Generator) -> np.ndarray:
    """A total least-squares line through one noisy edge point per pixel of the edge."""
    m = edge.line[:2]
    along = np.array([-m[1], m[0]])
    t = np.arange(-edge.length_px / 2, edge.length_px / 2)
    sd = np.sqrt(edge_variance_px2(edge.snr, edge.blur_px))
    pts = edge.centroid + t[:, None] * along + rng.normal(scale=sd, size=len(t))[:, None] * m
    c = pts.mean(axis=0)
    n = np.linalg.svd(pts - c)[2][-1]
    n = n if n @ m > 0 else -n
    return np.append(n, -n @ c)


@pytest.mark.parametrize("seed", range(2))
def test_axis_bound_is_the_ideal_estimators_covariance(seed):
    from pipevision.vision.pose.plane_noise import plane_normal_cov

    rng = np.random.default_rng(seed)
    p = np.array([rng.uniform(-0.2, 0.2), rng.uniform(-0.1, 0.1), rng.uniform(1.2, 2.2)])
    u = np.array([1.0, rng.uniform(-0.3, 0.3), rng.uniform(-0.3, 0.3)])
    u /= np.linalg.norm(u)
    edges = _edges(p, u, snr=15.0, blur=1.2)
    bound = axis_bound(edges, p, u, R_PIPE)
    B = perpendicular_basis(u)
    covs = [plane_normal_cov(e.line, K, edge_noise(e), e.T_cam_camX[:3, :3]) for e in edges]
    C = np.array([e.T_cam_camX[:3, 3] for e in edges])
    errs = []
    for _ in range(300):
        planes = [plane_from_line(_noisy_line(e, rng), K, e.T_cam_camX) for e in edges]
        ax = fit_axis(
            np.array(planes), R_PIPE, centres=C, normal_covs=np.array(covs), robust="none",
            refit_radius=False, reference=p,
        )  # fmt: skip
        assert ax is not None
        d = ax.direction if ax.direction @ u > 0 else -ax.direction
        errs.append(np.concatenate([B.T @ (ax.point - p), B.T @ (d - u)]))
    emp = np.cov(np.array(errs).T)
    G = np.zeros((4, 6))
    G[:2, :3], G[2:, 3:] = B.T, B.T
    crb = G @ bound.axis.cov @ G.T
    for i in range(4):
        assert emp[i, i] == pytest.approx(crb[i, i], rel=0.25), (i, emp[i, i], crb[i, i])
    # and the estimator's own covariance is that bound (Gaussian noise, linear enough)
    np.testing.assert_allclose(G @ ax.cov @ G.T, crb, rtol=0.05, atol=1e-3 * np.abs(crb).max())


def test_end_bound_from_a_terminal_edge():
    p, u = np.array([0.0, 0.05, 1.5]), np.array([1.0, 0.0, 0.2])
    u /= np.linalg.norm(u)
    edges = _edges(p, u, snr=15.0, blur=1.2)
    end = p - 0.4 * u
    pl = terminal_plane(end, u, R_PIPE, np.zeros(3))
    # its image line: the plane through the camera centre, K^-T n
    line = np.linalg.inv(K).T @ pl[:3]
    line /= np.hypot(*line[:2])
    e_px = K @ end
    e_px = e_px[:2] / e_px[2]
    term = EdgeLine(line, e_px, 40.0, 15.0, 1.2, K, np.eye(4))
    b1 = axis_bound(edges, p, u, R_PIPE, [term])
    b2 = axis_bound(edges, p, u, R_PIPE, [term, term])
    assert b1.var_end_along is not None and b2.var_end_along is not None
    assert 0 < b2.var_end_along < b1.var_end_along  # a second terminal view adds information
    assert axis_bound(edges, p, u, R_PIPE).var_end_along is None
