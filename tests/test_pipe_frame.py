"""End point from the terminal plane, and the gravity-aligned frames end / pipe / grasp."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import expected_T_cam_pipe, scene_truth

from pipevision.transforms import check_T
from pipevision.vision.pose.axis_basis import perpendicular_basis
from pipevision.vision.pose.cylinder import fit_axis, tangent_planes
from pipevision.vision.pose.pipe_frame import (
    PipeFrameConfig,
    along_axis,
    end_point,
    fuse_crossings,
    pipe_frames,
    point_cov,
    terminal_plane,
)

R_PIPE = 0.05
C_RIGHT = np.array([0.28, 0.0, 0.0])
CENTRES = np.array([np.zeros(3), np.zeros(3), C_RIGHT, C_RIGHT])


def _pipe(rng):
    """A 1 m pipe: (mid-point, unit direction from end 0 to end 1, end 0), in view."""
    mid = np.array([*rng.uniform(-0.3, 0.3, 2), rng.uniform(1.2, 3.0)])
    u = np.array([*rng.normal(size=2), rng.normal(scale=0.3)])
    u /= np.linalg.norm(u)
    return mid, u, mid - 0.5 * u


def _axis(mid, u, planes=None, sigma=1e-3):
    if planes is None:
        planes = np.vstack([tangent_planes(mid, u, R_PIPE, c) for c in (np.zeros(3), C_RIGHT)])
    return fit_axis(planes, R_PIPE, centres=CENTRES, sigma_rad=sigma)


def _rotate_normal(plane, centre, sigma, rng):
    n = plane[:3] + rng.normal(scale=sigma, size=3)
    n -= (n - plane[:3]) @ plane[:3] * plane[:3]
    n /= np.linalg.norm(n)
    return np.append(n, -n @ centre)


def test_terminal_plane_supports_the_end_cap():
    rng = np.random.default_rng(0)
    for _ in range(10):
        _, u, E = _pipe(rng)
        c = rng.normal(scale=0.2, size=3)
        pl = terminal_plane(E, u, R_PIPE, c)
        assert pl[:3] @ c + pl[3] == pytest.approx(0.0, abs=1e-12)
        assert pl[:3] @ u > 0  # the pipe (x from E) is on the positive side
        B = perpendicular_basis(u)
        th = np.linspace(0, 2 * np.pi, 7200, endpoint=False)
        rim = E + R_PIPE * (np.cos(th)[:, None] * B[:, 0] + np.sin(th)[:, None] * B[:, 1])
        h = rim @ pl[:3] + pl[3]
        assert h.min() == pytest.approx(0.0, abs=1e-8) and h.min() > -1e-12


def test_end_point_is_exact_from_an_exact_terminal_plane():
    rng = np.random.default_rng(1)
    for _ in range(20):
        mid, u, E = _pipe(rng)
        axis = _axis(mid, u)
        for c in (np.zeros(3), C_RIGHT):
            end = end_point(axis, terminal_plane(E, u, R_PIPE, c), centre=c)
            assert end is not None
            np.testing.assert_allclose(end.point, E, atol=1e-9)
            np.testing.assert_allclose(end.direction, u, atol=1e-12)  # into the pipe
            # Without the rim correction: the raw crossing, r tan(phi) outside the cap.
            raw = end_point(axis, terminal_plane(E, u, R_PIPE, c), centre=c, rim_correction=False)
            np.testing.assert_allclose(raw.point, E - R_PIPE * np.tan(raw.incidence_rad) * u)
            assert end.sigma_along > 0 and np.all(np.linalg.eigvalsh(end.cov) > -1e-15)


def test_end_point_is_none_when_the_plane_is_near_parallel_to_the_axis():
    mid, u = np.array([0.0, 0.0, 2.0]), np.array([1.0, 0.0, 0.0])
    axis = _axis(mid, u)
    n = np.array([np.cos(1.3), 0.0, np.sin(1.3)])  # 74 deg from the axis, through the origin
    assert end_point(axis, np.append(n, 0.0)) is None
    assert end_point(axis, np.append(n, 0.0), max_incidence_rad=1.4) is not None
    with pytest.raises(ValueError, match="finite"):
        end_point(axis, np.zeros(4))


def test_crossing_jacobian_matches_finite_differences():
    """d(p + s u)/d[p; u], s = -(m . p + delta) / (m . u), against central differences."""
    from pipevision.vision.pose.end_kernel import crossing_jacobian

    rng = np.random.default_rng(5)
    for _ in range(10):
        p, u = rng.normal(size=3), rng.normal(size=3)
        m = rng.normal(size=3)
        m, delta = m / np.linalg.norm(m), rng.normal()

        def crossing(x, m=m, delta=delta):
            q, v = x[:3], x[3:]
            return q - (m @ q + delta) / (m @ v) * v

        x0, h = np.concatenate([p, u]), 1e-6
        fd = np.column_stack([(crossing(x0 + h * e) - crossing(x0 - h * e)) / (2 * h)
                              for e in np.eye(6)])  # fmt: skip
        s = -(m @ p + delta) / (m @ u)
        assert np.allclose(crossing_jacobian(u, m, s), fd, rtol=1e-6, atol=1e-6)


def test_end_point_normal_cov_of_an_isotropic_noise_is_the_sigma_fit():
    """A terminal normal covariance sigma^2 (I - m m^T) gives the end the covariance of the
    isotropic `sigma_rad` (the two branches of the plane's variance along the axis agree)."""
    rng = np.random.default_rng(8)
    mid, u, E = _pipe(rng)
    axis = _axis(mid, u)
    term = terminal_plane(E, u, R_PIPE, C_RIGHT)
    m = term[:3] / np.linalg.norm(term[:3])
    a = end_point(axis, term, centre=C_RIGHT, sigma_rad=2e-3)
    b = end_point(axis, term, centre=C_RIGHT, normal_cov=4e-6 * (np.eye(3) - np.outer(m, m)))
    assert a is not None and b is not None
    assert b.var_terminal == pytest.approx(a.var_terminal, rel=1e-12)
    assert np.allclose(b.cov, a.cov, rtol=1e-12, atol=1e-20)


def test_end_and_mid_point_covariances_match_noisy_fits():
    """Noisy limb and terminal planes: NEES of the 3D end and mid-pipe points ~ 3."""
    rng = np.random.default_rng(2)
    sigma, sigma_end = 5e-4, 1.5e-3
    mid, u, E = _pipe(rng)
    limbs = np.vstack([tangent_planes(mid, u, R_PIPE, c) for c in (np.zeros(3), C_RIGHT)])
    term = terminal_plane(E, u, R_PIPE, np.zeros(3))
    ref_axis = _axis(mid, u, limbs, sigma)
    ref = end_point(ref_axis, term, sigma_rad=sigma_end)
    cov_mid = point_cov(ref_axis, ref, 0.5)
    nees_end, nees_mid = [], []
    for _ in range(300):
        noisy = np.array(
            [_rotate_normal(p, c, sigma, rng) for p, c in zip(limbs, CENTRES, strict=True)]
        )
        axis = _axis(mid, u, noisy, sigma)
        end = end_point(
            axis, _rotate_normal(term, np.zeros(3), sigma_end, rng), sigma_rad=sigma_end
        )
        e = end.point - E
        nees_end.append(e @ np.linalg.solve(ref.cov, e))
        e = end.point + 0.5 * end.direction - mid
        nees_mid.append(e @ np.linalg.solve(cov_mid, e))
    assert 2.5 < np.mean(nees_end) < 3.6  # chi2(3) mean 3
    assert 2.5 < np.mean(nees_mid) < 3.6


def test_pipe_frames_are_orthonormal_gravity_aligned_and_into_the_pipe():
    rng = np.random.default_rng(3)
    cfg = PipeFrameConfig(length_m=1.0, grasp_xyz_m=(0.1, 0.0, -0.02), grasp_rpy_rad=(0, 0, 0.3))
    for _ in range(20):
        mid, u, E = _pipe(rng)
        axis = _axis(mid, u)
        g = rng.normal(size=3)
        end = end_point(axis, terminal_plane(E, u, R_PIPE, np.zeros(3)))
        frames = pipe_frames(axis, end, 9.81 * g, cfg.length_m, cfg.T_pipe_grasp)
        assert frames.reason == "ok"
        for T in (frames.T_cam_end, frames.T_cam_pipe, frames.T_cam_grasp):
            check_T(T, tol=1e-12)
            R = T[:3, :3]
            np.testing.assert_allclose(np.cross(R[:, 0], R[:, 1]), R[:, 2], atol=1e-12)
        R = frames.T_cam_pipe[:3, :3]
        g_perp = g - (g @ u) * u
        np.testing.assert_allclose(R[:, 2], g_perp / np.linalg.norm(g_perp), atol=1e-12)
        np.testing.assert_allclose(R[:, 0], u, atol=1e-12)  # x from the terminal into the pipe
        np.testing.assert_allclose(frames.T_cam_end[:3, 3], E, atol=1e-9)
        np.testing.assert_allclose(frames.T_cam_pipe[:3, 3], mid, atol=1e-9)
        np.testing.assert_allclose(
            frames.T_cam_grasp, frames.T_cam_pipe @ cfg.T_pipe_grasp, atol=1e-12
        )
        np.testing.assert_allclose(frames.cov_p_pipe, point_cov(axis, end, 0.5), atol=1e-15)


def test_the_other_end_flips_x_and_y_but_not_z():
    rng = np.random.default_rng(4)
    mid, u, E0 = _pipe(rng)
    axis = _axis(mid, u)
    g = np.array([0.0, 1.0, 0.2])
    f0 = pipe_frames(axis, end_point(axis, terminal_plane(E0, u, R_PIPE, np.zeros(3))), g, 1.0)
    f1 = pipe_frames(axis, end_point(axis, terminal_plane(E0 + u, -u, R_PIPE, C_RIGHT)), g, 1.0)
    np.testing.assert_allclose(f1.T_cam_pipe[:3, 3], f0.T_cam_pipe[:3, 3], atol=1e-9)
    np.testing.assert_allclose(f1.T_cam_pipe[:3, :3] @ np.diag([-1, -1, 1]), f0.T_cam_pipe[:3, :3])


def test_pipe_frames_say_why_they_are_missing():
    mid, u, E = _pipe(np.random.default_rng(5))
    axis = _axis(mid, u)
    end = end_point(axis, terminal_plane(E, u, R_PIPE, np.zeros(3)))
    f = pipe_frames(axis, None, [0, 1, 0], 1.0)
    assert f.T_cam_pipe is None and f.T_cam_end is None and "terminal" in f.reason
    f = pipe_frames(axis, end, None, 1.0)
    assert f.T_cam_grasp is None and "gravity" in f.reason
    f = pipe_frames(axis, end, u + 1e-3, 1.0)
    assert f.T_cam_pipe is None and "parallel" in f.reason
    with pytest.raises(ValueError, match="gravity_cam"):
        pipe_frames(axis, end, [0, 0, 0], 1.0)


def test_along_axis_gives_a_tracker_measurement():
    mid, u, E = _pipe(np.random.default_rng(6))
    axis = _axis(mid, u)
    end = end_point(axis, terminal_plane(E, u, R_PIPE, np.zeros(3)))
    p, x, cov = along_axis(axis, end, 0.5)
    np.testing.assert_allclose(p, mid, atol=1e-9)
    np.testing.assert_allclose(x, u, atol=1e-12)
    assert cov.shape == (6, 6) and np.linalg.eigvalsh(cov).min() > -1e-15
    np.testing.assert_allclose(cov[3:, 3:], axis.cov_dir, atol=1e-18)


def test_grasp_config_builds_a_rigid_transform():
    T = PipeFrameConfig(grasp_xyz_m=(0.1, 0.2, 0.3), grasp_rpy_rad=(0.1, -0.2, 0.3)).T_pipe_grasp
    check_T(T, tol=1e-12)
    np.testing.assert_allclose(T[:3, 3], [0.1, 0.2, 0.3])
    np.testing.assert_allclose(PipeFrameConfig().T_pipe_grasp, np.eye(4))


def test_truth_geometry_gives_the_true_pipe_pose(sim_rig, robot):
    """Renderer truth of seeded scenes (no render): exact planes -> the pipe frame (end 0).

    The expected frame is built from the true end points and gravity by first principles
    (conftest.expected_T_cam_pipe), not by the estimator's frame_from_axis_and_gravity.
    """
    for seed in range(5):
        scene, truth = scene_truth(sim_rig, robot, seed)
        pipe = truth.pipes[0]
        c_r = truth.T_cam_right[:3, 3]
        limbs = np.vstack(
            [tangent_planes(pipe.axis_point, pipe.axis_dir, pipe.radius, c) for c in (0 * c_r, c_r)]
        )
        axis = fit_axis(limbs, pipe.radius, centres=np.array([0 * c_r, 0 * c_r, c_r, c_r]))
        term = terminal_plane(pipe.end_points[0], pipe.axis_dir, pipe.radius, np.zeros(3))
        frames = pipe_frames(axis, end_point(axis, term), truth.gravity_cam, pipe.length)
        expected = expected_T_cam_pipe(pipe.end_points, truth.gravity_cam)
        np.testing.assert_allclose(frames.T_cam_pipe, expected, atol=1e-9)


def test_renderer_truth_frame_follows_docs_frames(sim_rig, robot):
    """The renderer's PipeTruth.T_cam_pipe (used as truth elsewhere) is the documented frame."""
    for seed in range(10):
        _, truth = scene_truth(sim_rig, robot, seed)
        for pipe in truth.pipes:
            T = pipe.T_cam_pipe
            np.testing.assert_allclose(
                T, expected_T_cam_pipe(pipe.end_points, truth.gravity_cam), atol=1e-12
            )
            assert T[:3, 2] @ truth.gravity_cam > 0  # z points down, with gravity


def test_fused_crossings_that_disagree_by_many_sigma_take_their_scatter():
    """Two terminals of one end: consistent, the fused variance is their inverse-variance
    sum's; 4 cm apart (a terminal on a wrong edge), the fused variance covers the gap."""
    rng = np.random.default_rng(3)
    mid, u, E = _pipe(rng)
    axis = _axis(mid, u)
    cands = []
    for c in (np.zeros(3), C_RIGHT):
        plane = _rotate_normal(terminal_plane(E, u, R_PIPE, c), c, 1e-3, rng)
        cands.append(end_point(axis, plane, centre=c, sigma_rad=1e-3))
    a, b = cands
    assert a is not None and b is not None
    var_fused = 1.0 / (1.0 / a.var_terminal + 1.0 / b.var_terminal)
    ok = fuse_crossings(axis, [a, b])
    assert ok.var_terminal == pytest.approx(var_fused, rel=1e-9)
    assert fuse_crossings(axis, [a]) is a
    d = axis.direction
    far = type(b)(
        b.point + 0.04 * d, b.cov, b.sigma_along, b.direction, b.crossing, b.incidence_rad,
        b.terminal_plane, b.var_terminal,
    )  # fmt: skip
    bad = fuse_crossings(axis, [a, far])
    gap = float((far.point - a.point) @ d)
    assert bad.var_terminal > var_fused * 10
    # the error of the fused point from either candidate is within ~1 sigma of the fused end
    for x in (a, far):
        assert abs((bad.point - x.point) @ d) < 1.5 * bad.sigma_along
    assert 0.03 < abs(gap) < 0.05
