"""Cylinder axis from tangent planes: exactness, covariance, robustness, radius, truth geometry."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import make_scene
from scipy.spatial.transform import Rotation

from pipevision.sim.render.renderer import Renderer
from pipevision.transforms import invert_T, make_T
from pipevision.vision.image.detect2d import StereoDetector2D
from pipevision.vision.pose.axis_basis import perpendicular_basis
from pipevision.vision.pose.cylinder import (
    fit_axis,
    plane_from_line,
    tangent_planes,
    transform_plane,
)

R_PIPE = 0.05


def _random_rig(rng):
    """T_cam_right: baseline 0.1-0.5 m along x, the right camera turned by up to ~3 deg."""
    R = Rotation.from_rotvec(rng.normal(scale=0.03, size=3)).as_matrix()
    t = np.array([rng.uniform(0.1, 0.5), *rng.normal(scale=0.01, size=2)])
    return make_T(R, t)


def _random_cylinder(rng):
    """A random axis (point, unit direction) in front of the cameras, >= 0.4 m from the origin."""
    while True:
        p = np.array([*rng.uniform(-0.4, 0.4, 2), rng.uniform(0.8, 3.5)])
        u = rng.normal(size=3)
        u /= np.linalg.norm(u)
        if np.linalg.norm(p - (p @ u) * u) > 0.4:
            return p, u


def _stereo_planes(p, u, r, T_cam_right):
    c_r = T_cam_right[:3, 3]
    planes = np.vstack([tangent_planes(p, u, r, np.zeros(3)), tangent_planes(p, u, r, c_r)])
    centres = np.array([np.zeros(3), np.zeros(3), c_r, c_r])
    return planes, centres


def _perturb(planes, centres, sigma, rng):
    """Rotate each plane's normal about its centre by an isotropic small angle (the noise model)."""
    out = []
    for pl, c in zip(planes, centres, strict=True):
        n = pl[:3]
        v = rng.normal(scale=sigma, size=3)
        n2 = n + v - (v @ n) * n
        n2 /= np.linalg.norm(n2)
        out.append(np.append(n2, -n2 @ c))
    return np.array(out)


def _line_error(axis, p, u):
    """(angle [rad], distance of the true point p from the fitted line [m])."""
    angle = np.arctan2(np.linalg.norm(np.cross(axis.direction, u)), abs(axis.direction @ u))
    w = p - axis.point
    return angle, np.linalg.norm(w - (w @ axis.direction) * axis.direction)


def _nees(axis, ref_axis):
    d = axis.direction * np.sign(axis.direction @ ref_axis.direction)
    e = np.concatenate([axis.point - ref_axis.point, d - ref_axis.direction])
    return e @ np.linalg.pinv(ref_axis.cov, rcond=1e-9) @ e


def test_tangent_planes_touch_the_cylinder_with_it_on_the_positive_side():
    rng = np.random.default_rng(0)
    for _ in range(10):
        p, u = _random_cylinder(rng)
        c = rng.normal(scale=0.3, size=3)
        planes = tangent_planes(p, u, R_PIPE, c)
        B = perpendicular_basis(u)
        th = np.linspace(0, 2 * np.pi, 7200, endpoint=False)
        ring = p + R_PIPE * (np.cos(th)[:, None] * B[:, 0] + np.sin(th)[:, None] * B[:, 1])
        for pl in planes:
            assert np.linalg.norm(pl[:3]) == pytest.approx(1.0)
            assert pl[:3] @ c + pl[3] == pytest.approx(0.0, abs=1e-12)  # through the centre
            assert pl[:3] @ u == pytest.approx(0.0, abs=1e-12)
            assert pl[:3] @ (p + 3 * u) + pl[3] == pytest.approx(R_PIPE, abs=1e-12)
            h = ring @ pl[:3] + pl[3]
            assert h.min() == pytest.approx(0.0, abs=1e-8) and h.min() > -1e-12
        assert abs(planes[0, :3] @ planes[1, :3]) < 1 - 1e-6  # two distinct limbs


def test_tangent_planes_reject_a_centre_inside_the_cylinder():
    with pytest.raises(ValueError, match="inside the radius"):
        tangent_planes([0, 0, 1], [1, 0, 0], 0.05, [0.5, 0.01, 1.0])


def test_transform_plane_keeps_points_on_the_plane():
    rng = np.random.default_rng(1)
    for _ in range(10):
        T_a_b = _random_rig(rng)
        n = rng.normal(size=3)
        n /= np.linalg.norm(n)
        plane_b = np.append(n, rng.normal())
        X_b = rng.normal(size=(5, 3))
        X_b -= np.outer(X_b @ n + plane_b[3], n)  # onto the plane
        X_a = X_b @ T_a_b[:3, :3].T + T_a_b[:3, 3]
        plane_a = transform_plane(T_a_b, plane_b)
        np.testing.assert_allclose(X_a @ plane_a[:3] + plane_a[3], 0, atol=1e-12)
        np.testing.assert_allclose(transform_plane(invert_T(T_a_b), plane_a), plane_b, atol=1e-12)


def test_plane_from_line_gives_the_limb_plane_with_its_sign(sim_rig):
    """Project the exact limb into each image, back-project it: the same signed plane."""
    rng = np.random.default_rng(2)
    T_cam_right = invert_T(sim_rig.T_right_left)
    for _ in range(10):
        p, u = _random_cylinder(rng)
        planes, _ = _stereo_planes(p, u, R_PIPE, T_cam_right)
        for pl, K, T_cam_X in (
            (planes[0], sim_rig.left.K, np.eye(4)),
            (planes[1], sim_rig.left.K, np.eye(4)),
            (planes[2], sim_rig.right.K, T_cam_right),
            (planes[3], sim_rig.right.K, T_cam_right),
        ):
            pl_X = transform_plane(invert_T(T_cam_X), pl)
            line = np.linalg.solve(K.T, pl_X[:3])  # l = K^-T n: the limb's image line
            line /= np.hypot(line[0], line[1]) * rng.uniform(0.5, 2.0)  # any positive scale
            # The image of the axis (pipe inside) is on the line's positive side.
            X = invert_T(T_cam_X) @ np.append(p, 1.0)
            uv1 = K @ X[:3] / X[2]
            assert line @ uv1 > 0
            np.testing.assert_allclose(plane_from_line(line, K, T_cam_X), pl, atol=1e-12)
    with pytest.raises(ValueError, match="T_cam_camX"):
        plane_from_line([1, 0, -5], sim_rig.left.K, np.ones((4, 4)))


def test_exact_stereo_planes_give_the_exact_axis_and_radius():
    rng = np.random.default_rng(3)
    for _ in range(20):
        p, u = _random_cylinder(rng)
        r = rng.uniform(0.02, 0.15)
        planes, centres = _stereo_planes(p, u, r, _random_rig(rng))
        axis = fit_axis(planes, r, centres=centres)
        assert axis is not None
        angle, dist = _line_error(axis, p, u)
        assert angle < 1e-9 and dist < 1e-9
        assert axis.point @ axis.direction == pytest.approx(0.0, abs=1e-9)  # closest to origin
        np.testing.assert_allclose(axis.residuals, 0, atol=1e-9)
        np.testing.assert_allclose(axis.tilt_residuals, 0, atol=1e-9)
        assert axis.radius_fit == pytest.approx(r, abs=1e-9) and axis.radius_note == "ok"
        assert (axis.cameras_used, axis.n_planes, axis.dof) == ("both", 4, 4)
        np.testing.assert_allclose(axis.weights, 1.0)


@pytest.mark.parametrize("side", ["left", "right"])
def test_one_cameras_two_planes_give_the_exact_axis(side):
    rng = np.random.default_rng(4)
    for _ in range(20):
        p, u = _random_cylinder(rng)
        planes, centres = _stereo_planes(p, u, R_PIPE, _random_rig(rng))
        sl = slice(0, 2) if side == "left" else slice(2, 4)
        axis = fit_axis(planes[sl], R_PIPE, centres=centres[sl])
        angle, dist = _line_error(axis, p, u)
        assert angle < 1e-9 and dist < 1e-9
        assert axis.cameras_used == side and axis.dof == 0
        assert axis.radius_fit is None and "needs >= 3" in axis.radius_note
        assert np.all(np.isfinite(axis.cov)) and np.linalg.matrix_rank(axis.cov, tol=1e-12) == 4


def test_reference_sets_the_returned_point():
    rng = np.random.default_rng(5)
    p, u = _random_cylinder(rng)
    planes, centres = _stereo_planes(p, u, R_PIPE, _random_rig(rng))
    ref = p + 0.37 * u + np.array([0.1, -0.2, 0.05])
    axis = fit_axis(planes, R_PIPE, centres=centres, reference=ref)
    np.testing.assert_allclose(axis.point, p + ((ref - p) @ u) * u, atol=1e-9)
    foot, cov = axis.point_at(p + 2 * u)
    np.testing.assert_allclose(foot, p + 2 * u, atol=1e-9)
    assert cov.shape == (3, 3)


def test_planes_without_a_common_line_give_none_and_bad_input_raises():
    plane = np.array([0.0, 1.0, 0.0, -0.2])
    assert fit_axis(np.vstack([plane, plane]), R_PIPE) is None
    with pytest.raises(ValueError, match="k >= 2"):
        fit_axis(plane[None], R_PIPE)
    with pytest.raises(ValueError, match="radius must be > 0"):
        fit_axis(np.vstack([plane, [1, 0, 0, 0]]), 0.0)
    with pytest.raises(ValueError, match="robust must be"):
        fit_axis(np.vstack([plane, [1, 0, 0, 0]]), R_PIPE, robust="cauchy")


@pytest.mark.parametrize("n_planes", [4, 2])
def test_covariance_matches_the_spread_of_noisy_fits(n_planes):
    """Normalised estimation error squared over seeded trials: mean ~ 4 (the line's 4 dof)."""
    rng = np.random.default_rng(6)
    sigma = 1e-3
    T_cam_right = _random_rig(rng)
    for _ in range(3):
        p, u = _random_cylinder(rng)
        planes, centres = _stereo_planes(p, u, R_PIPE, T_cam_right)
        planes, centres = planes[:n_planes], centres[:n_planes]
        truth = fit_axis(planes, R_PIPE, centres=centres, sigma_rad=sigma)
        nees = [
            _nees(
                fit_axis(
                    _perturb(planes, centres, sigma, rng),
                    R_PIPE,
                    centres=centres,
                    sigma_rad=sigma,
                    robust="none",
                ),
                truth,
            )
            for _ in range(300)
        ]
        assert 3.3 < np.mean(nees) < 4.8  # chi2(4) mean 4, sd of a 300-mean 0.16


def test_radius_estimate_and_its_sigma_match_noisy_fits():
    rng = np.random.default_rng(7)
    sigma = 5e-4
    p, u = np.array([0.05, 0.1, 1.5]), np.array([0.0, 0.6, 0.8])  # across the baseline
    planes, centres = _stereo_planes(p, u, R_PIPE, make_T(np.eye(3), [0.28, 0, 0]))
    fits = [
        fit_axis(_perturb(planes, centres, sigma, rng), R_PIPE, centres=centres, sigma_rad=sigma)
        for _ in range(300)
    ]
    r = np.array([f.radius_fit for f in fits])
    predicted = np.median([f.radius_sigma for f in fits])
    assert abs(r.mean() - R_PIPE) < 4 * r.std() / np.sqrt(len(r))
    assert 0.7 < r.std() / predicted < 1.4


def test_pipe_parallel_to_the_baseline_gives_no_radius_but_the_axis():
    u = np.array([np.cos(0.02), 0.0, np.sin(0.02)])  # 1.1 deg from the baseline (x)
    p = np.array([0.0, 0.15, 2.0])
    planes, centres = _stereo_planes(p, u, R_PIPE, make_T(np.eye(3), [0.28, 0, 0]))
    axis = fit_axis(planes, R_PIPE, centres=centres)
    assert axis.radius_fit is None and axis.radius_sigma is None
    assert "parallel to the baseline" in axis.radius_note
    angle, dist = _line_error(axis, p, u)
    assert angle < 1e-9 and dist < 1e-9


def test_huber_downweights_an_outlier_plane():
    """Six limb planes (three viewpoints) and one rotated by 1 deg: Huber finds it."""
    rng = np.random.default_rng(8)
    sigma = 3e-4
    gain = []
    for _ in range(10):
        p, u = _random_cylinder(rng)
        c3 = np.array([0.14, 0.2, 0.0])
        planes, centres = _stereo_planes(p, u, R_PIPE, make_T(np.eye(3), [0.28, 0, 0]))
        planes = np.vstack([planes, tangent_planes(p, u, R_PIPE, c3)])
        centres = np.vstack([centres, [c3, c3]])
        noisy = _perturb(planes, centres, sigma, rng)
        bad = _perturb(noisy[[3]], centres[[3]], 0.0, rng)[0]
        axis_turn = Rotation.from_rotvec(np.deg2rad(1.0) * np.cross(bad[:3], u)).as_matrix()
        n_bad = axis_turn @ bad[:3]
        noisy[3] = np.append(n_bad, -n_bad @ centres[3])
        ls = fit_axis(noisy, R_PIPE, centres=centres, sigma_rad=sigma, robust="none")
        hub = fit_axis(noisy, R_PIPE, centres=centres, sigma_rad=sigma, robust="huber")
        assert hub.weights[3] < 0.2 and hub.weights[3] < 0.5 * np.delete(hub.weights, 3).min()
        gain.append(_line_error(ls, p, u)[1] / max(_line_error(hub, p, u)[1], 1e-12))
    assert np.median(gain) > 3


def test_rendered_pairs_detected_limbs_give_the_true_axis(small_rig, robot):
    """Seeded scenes rendered at 323x241, limbs found by the 2D detector -> the scene's axis.

    The expectation is the scene's own pipe (the renderer's geometry), the planes come from
    detected image lines: nothing of the fit's input is computed by cylinder.py.
    """
    renderer = Renderer(small_rig, "clear", robot=robot)
    detector = StereoDetector2D(small_rig, robot)
    T_cam_right = invert_T(small_rig.T_right_left)
    c_r = T_cam_right[:3, 3]
    for seed in range(6):
        scene = make_scene(robot, seed, arm="stowed")
        pair = renderer.render(scene, seed)
        s2d = detector.detect(pair.left, pair.right, scene.q_arm)
        assert s2d.left.found and s2d.right.found, seed
        planes = [
            plane_from_line(ln.line, cam.K, T)
            for d, cam, T in (
                (s2d.left, small_rig.left, None),
                (s2d.right, small_rig.right, T_cam_right),
            )
            for ln in (d.lines.upper, d.lines.lower)
        ]
        axis = fit_axis(np.array(planes), R_PIPE, centres=np.array([0 * c_r, 0 * c_r, c_r, c_r]))
        pipe = pair.truth.pipes[0]
        angle, dist = _line_error(axis, pipe.axis_point, pipe.axis_dir)
        # 1 px of disparity at 2 m is ~5 cm of depth at this resolution: 1% of the range
        assert np.degrees(angle) < 0.5 and dist < 0.01 * np.linalg.norm(pipe.axis_point), seed


def test_perpendicular_basis_is_orthonormal_and_right_handed():
    rng = np.random.default_rng(9)
    for u in [*rng.normal(size=(50, 3)), np.eye(3)[0], -np.eye(3)[2]]:
        u = u / np.linalg.norm(u)
        B = perpendicular_basis(u)
        np.testing.assert_allclose(B.T @ B, np.eye(2), atol=1e-12)
        np.testing.assert_allclose(B.T @ u, 0, atol=1e-12)
        np.testing.assert_allclose(np.cross(B[:, 0], B[:, 1]), u, atol=1e-12)


def _iso(N):
    return np.ascontiguousarray(np.eye(3)[None] - N[:, :, None] * N[:, None, :])


def _numpy_refinement(N, dd, C, w, radius, sigma, ref, p, u, huber_k, max_iter):
    """The Gauss-Newton of `fit_axis` written with the module's numpy functions (reference)."""
    from pipevision.vision.pose.cylinder import _jacobian, _whitened

    omega = np.ones(len(dd))
    B = perpendicular_basis(u)
    for _ in range(max_iter):
        e, L = _whitened(N, dd, C, p, u, radius, w, sigma)
        m = np.linalg.norm(e, axis=1)
        omega = np.where(m <= huber_k, 1.0, huber_k / np.maximum(m, 1e-300))
        J = _jacobian(N @ B, L)
        H = np.einsum("kia,kib,k->ab", J, J, omega)
        step = -np.linalg.solve(H, np.einsum("kia,ki,k->a", J, e, omega))
        u = u + B @ step[2:]
        u /= np.linalg.norm(u)
        p = p + B @ step[:2]
        p = p + ((ref - p) @ u) * u
        B = perpendicular_basis(u)
        if np.linalg.norm(step) < 1e-13:
            break
    return p, u, omega


@pytest.mark.parametrize("seed", range(6))
def test_compiled_refinement_is_the_numpy_gauss_newton(seed):
    """axis_kernel.refine_axis against the same loop in numpy: noisy stereo planes, an outlier
    plane (Huber weights below 1), a start off the truth; and its basis as perpendicular_basis."""
    from pipevision.vision.pose.axis_kernel import basis, refine_axis

    rng = np.random.default_rng(seed)
    p_true, u_true = _random_cylinder(rng)
    planes, C = _stereo_planes(p_true, u_true, R_PIPE, _random_rig(rng))
    planes = _perturb(planes, C, 2e-3, rng)
    planes[seed % 4, 3] += 0.02  # an outlier
    N, dd = np.ascontiguousarray(planes[:, :3]), np.ascontiguousarray(planes[:, 3])
    w, ref = rng.uniform(0.5, 2.0, 4), np.zeros(3)
    u0 = u_true + rng.normal(scale=0.02, size=3)
    u0 /= np.linalg.norm(u0)
    p0 = p_true + rng.normal(scale=0.01, size=3)
    args = (N, dd, C, w, R_PIPE, 1e-3, ref, p0, u0)
    p, u, omega, e, H = refine_axis(*args, True, 2.0, 20, _iso(N))
    p_ref, u_ref, omega_ref = _numpy_refinement(*args, 2.0, 20)
    np.testing.assert_allclose(p, p_ref, atol=1e-12)
    np.testing.assert_allclose(u, u_ref, atol=1e-12)
    np.testing.assert_allclose(omega, omega_ref, atol=1e-9)
    # the residuals and normal matrix it returns: numpy's at the returned axis
    from pipevision.vision.pose.cylinder import _jacobian, _whitened

    e_ref, L = _whitened(N, dd, C, p, u, R_PIPE, w, 1e-3)
    J = _jacobian(N @ perpendicular_basis(u), L)
    np.testing.assert_allclose(e, e_ref, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(H, np.einsum("kia,kib,k->ab", J, J, omega), rtol=1e-9)
    assert omega.min() < 1.0, "the outlier plane is down-weighted"
    for v in (u, np.array([1.0, 0.0, 0.0]), np.array([0.0, 0.6, 0.8]), -u0):
        b1, b2 = basis(v / np.linalg.norm(v))
        np.testing.assert_allclose(
            np.column_stack([b1, b2]), perpendicular_basis(v / np.linalg.norm(v))
        )


def test_a_pivot_on_the_axis_gives_no_axis_not_an_error():
    """A plane pivoting at the axis point has offset residuals with no variance: the numpy
    whitening (`cylinder._whitened`) and the compiled loop both raise LinAlgError (they used to
    give NaNs and ZeroDivisionError), and fit_axis returns None (a failed frame, not a crash)."""
    from pipevision.vision.pose.axis_kernel import refine_axis

    rng = np.random.default_rng(7)
    p_true, u_true = _random_cylinder(rng)
    planes, C = _stereo_planes(p_true, u_true, R_PIPE, _random_rig(rng))
    N, dd = np.ascontiguousarray(planes[:, :3]), np.ascontiguousarray(planes[:, 3])
    args = (N, dd, C, np.ones(4), R_PIPE, 1e-3, np.zeros(3), C[0].copy(), u_true)
    with pytest.raises(np.linalg.LinAlgError):
        _numpy_refinement(*args, 2.0, 20)
    with pytest.raises(np.linalg.LinAlgError, match="not positive definite"):
        refine_axis(*args, True, 2.0, 20, _iso(N))
    start = fit_axis(planes, R_PIPE, centres=C, max_iter=0)  # the closed-form start point
    assert start is not None
    C_bad = C.copy()
    C_bad[0] = start.point
    assert fit_axis(planes, R_PIPE, centres=C_bad) is None
    assert fit_axis(planes, R_PIPE, centres=C) is not None
    # the radius re-fit's own iterates: a degenerate one ends the re-fit with a reason
    from pipevision.vision.pose.cylinder import _free_radius

    fit = (N, dd, C_bad, start.point, start.direction, R_PIPE, np.ones(4), np.ones(4), 1e-3, 1e3)
    r_fit, r_sigma, why = _free_radius(*fit)
    assert r_fit is None and r_sigma is None and "degenerate" in why
