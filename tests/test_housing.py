"""The flat-port camera model: round trips, Snell's law, the pinhole limit, a brute-force search."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import REPO
from scipy.optimize import minimize

from pipevision.calib_files.housing import find_housing, load_housing, save_housing
from pipevision.errors import CalibrationError
from pipevision.housing import FlatPort, RefractiveCamera, RefractiveRig


@pytest.fixture(scope="module")
def lens(sim_rig):
    return sim_rig.left.scaled(0.25)  # 323x241, the full calibration's distortion


def _ports():
    return [
        FlatPort(0.03, [0.0, 0.0, 1.0], 0.01, 1.49, 1.335),
        FlatPort(0.02, [0.03, -0.05, 1.0], 0.012, 1.52, 1.34),  # tilted 3.4 deg
        FlatPort(0.04, [-0.01, 0.02, 1.0], 0.0, 1.49, 1.335),  # no glass
    ]


def _image_grid(cam, step=7.0):
    w, h = cam.width, cam.height
    u, v = np.meshgrid(np.arange(-0.5, w - 0.5 + 1e-9, step), np.arange(-0.5, h - 0.5, step))
    corners = [[-0.5, -0.5], [w - 0.5, -0.5], [-0.5, h - 0.5], [w - 0.5, h - 0.5]]
    return np.vstack([np.column_stack([u.ravel(), v.ravel()]), corners])


@pytest.mark.parametrize("i_port", range(3))
def test_project_back_project_round_trip(lens, i_port):
    cam = RefractiveCamera(lens, _ports()[i_port])
    uv = _image_grid(cam)
    o, d = cam.water_rays(uv)
    assert np.all(np.isfinite(o)) and np.all(np.isfinite(d))
    np.testing.assert_allclose(np.linalg.norm(d, axis=1), 1.0, atol=1e-12)
    rng = np.random.default_rng(i_port)
    for s in (0.05, 0.5, 1.0, 3.0, 10.0):
        ranges = s * rng.uniform(0.8, 1.2, len(uv))
        back = cam.project(o + ranges[:, None] * d)
        assert np.max(np.abs(back - uv)) < 1e-6


def test_snell_at_both_surfaces(lens):
    port = FlatPort(0.025, [0.04, 0.02, 1.0], 0.01, 1.49, 1.335)
    cam = RefractiveCamera(lens, port)
    uv = _image_grid(cam, 13.0)
    o, w = cam.water_rays(uv)
    xy = lens.normalize(uv)
    a = np.column_stack([xy, np.ones(len(xy))])
    a /= np.linalg.norm(a, axis=1, keepdims=True)
    n = port.normal
    p1 = a * (port.d0_m / (a @ n))[:, None]  # the air ray on the inner surface
    np.testing.assert_allclose(o @ n, port.d0_m + port.thickness_m, atol=1e-14)
    g = o - p1
    g /= np.linalg.norm(g, axis=1, keepdims=True)

    def sin(x):
        return np.linalg.norm(np.cross(x, n), axis=1)

    np.testing.assert_allclose(1.0 * sin(a), port.n_glass * sin(g), atol=1e-12)
    np.testing.assert_allclose(port.n_glass * sin(g), port.n_water * sin(w), atol=1e-12)
    # all three directions in one plane with the normal, on the same side of it
    assert np.max(np.abs(np.einsum("ij,ij->i", np.cross(a, n), w))) < 1e-12
    assert np.all(np.einsum("ij,ij->i", np.cross(a, n), np.cross(w, n)) >= 0)
    assert np.all(w @ n > 0)


def test_equal_indices_and_no_glass_is_the_pinhole(lens):
    cam = RefractiveCamera(lens, FlatPort(0.03, [0.02, 0.01, 1.0], 0.0, 1.49, 1.0))
    uv = _image_grid(cam)
    o, d = cam.water_rays(uv)
    # the water ray is the air ray: it passes through the projection centre
    assert np.max(np.linalg.norm(np.cross(o, d), axis=1)) < 1e-14
    P = o + 2.0 * d
    np.testing.assert_allclose(cam.project(P), lens.project(P), atol=1e-9)
    # equal glass and water indices (1): any thickness is no port at all
    same = RefractiveCamera(lens, FlatPort(0.03, [0.0, 0.0, 1.0], 0.02, 1.0, 1.0))
    np.testing.assert_allclose(same.project(P), lens.project(P), atol=1e-9)


def test_projection_against_brute_force_search(lens):
    cam = RefractiveCamera(lens, FlatPort(0.035, [-0.03, 0.04, 1.0], 0.01, 1.49, 1.335))
    rng = np.random.default_rng(7)
    P = np.column_stack(
        [rng.uniform(-0.6, 0.6, 6), rng.uniform(-0.4, 0.4, 6), rng.uniform(1, 3, 6)]
    )
    uv_model = cam.project(P)

    def miss(uv, X):  # distance [m] of X from the pixel's water ray
        o, d = cam.water_rays(np.asarray(uv)[None])
        v = X - o[0]
        return float(np.linalg.norm(v - (v @ d[0]) * d[0]))

    u, v = np.meshgrid(np.arange(0, cam.width, 4.0), np.arange(0, cam.height, 4.0))
    grid = np.column_stack([u.ravel(), v.ravel()])
    og, dg = cam.water_rays(grid)
    for X, uv in zip(P, uv_model, strict=True):
        w = X - og
        dist = np.linalg.norm(w - np.sum(w * dg, axis=1)[:, None] * dg, axis=1)
        start = grid[np.argmin(dist)]
        res = minimize(miss, start, args=(X,), method="Nelder-Mead",
                       options={"xatol": 1e-8, "fatol": 1e-14, "maxiter": 4000})  # fmt: skip
        assert np.linalg.norm(res.x - uv) < 1e-4


def test_points_inside_the_housing_are_nan(lens):
    cam = RefractiveCamera(lens, FlatPort(0.03, [0.0, 0.0, 1.0], 0.01))
    uv = cam.project([[0.0, 0.0, 0.035], [0.1, 0.0, -1.0], [0.0, 0.0, 1.0]])
    assert np.isnan(uv[:2]).all() and np.isfinite(uv[2]).all()


def test_refraction_magnifies_by_about_the_water_index(lens):
    """Behind a flat port the view narrows: a point off axis images farther from the centre."""
    cam = RefractiveCamera(lens, FlatPort(0.03, [0.0, 0.0, 1.0], 0.01))
    P = np.array([[0.5, 0.3, 2.0]])
    du_water = cam.project(P)[0] - [lens.cx, lens.cy]
    du_air = lens.project(P)[0] - [lens.cx, lens.cy]
    assert 1.3 < np.linalg.norm(du_water) / np.linalg.norm(du_air) < 1.45  # ~ 1.335 and more


def test_housing_yaml_round_trip(tmp_path, sim_rig):
    rig = RefractiveRig(
        RefractiveCamera(sim_rig.left, _ports()[1]),
        RefractiveCamera(sim_rig.right, _ports()[0]),
        sim_rig.T_right_left,
    )
    save_housing(rig, tmp_path)
    back = find_housing(tmp_path)
    assert back is not None
    assert back.left == rig.left and back.right == rig.right
    np.testing.assert_array_equal(back.T_right_left, rig.T_right_left)
    assert find_housing(tmp_path / "nothing_here") is None


def test_housing_yaml_errors(tmp_path, sim_rig):
    rig = RefractiveRig(
        RefractiveCamera(sim_rig.left, _ports()[0]),
        RefractiveCamera(sim_rig.right, _ports()[0]),
        sim_rig.T_right_left,
    )
    save_housing(rig, tmp_path)
    path = tmp_path / "housing.yaml"
    text = path.read_text()
    path.write_text(text.replace("d0_m:", "d0:", 1))
    with pytest.raises(CalibrationError, match="missing field left.port.d0_m"):
        load_housing(tmp_path)
    path.write_text(text.replace("normal: [0.0, 0.0, 1.0]", "normal: [0.0, 1.0, 0.0]", 1))
    with pytest.raises(CalibrationError, match="does not face forward"):
        load_housing(path)
    path.write_text(text.replace("model: flat_port", "model: dome_port"))
    with pytest.raises(CalibrationError, match="expected 'flat_port'"):
        load_housing(path)


def test_round_trip_over_the_whole_full_resolution_image_of_calib_sim_port():
    """Every border pixel and a 3 px grid of calib/sim_port's 1292x964 ported cameras."""
    rig = load_housing(REPO / "calib" / "sim_port")
    for cam in (rig.left, rig.right):
        w, h = cam.width, cam.height
        assert (w, h) == (1292, 964)
        u, v = np.meshgrid(np.arange(0.0, w, 3.0), np.arange(0.0, h, 3.0))
        edge_u, edge_v = np.arange(-0.5, w - 0.5 + 1e-9, 1.0), np.arange(-0.5, h - 0.5 + 1e-9, 1.0)
        border = np.vstack([
            np.column_stack([edge_u, np.full_like(edge_u, -0.5)]),
            np.column_stack([edge_u, np.full_like(edge_u, h - 0.5)]),
            np.column_stack([np.full_like(edge_v, -0.5), edge_v]),
            np.column_stack([np.full_like(edge_v, w - 0.5), edge_v]),
        ])  # fmt: skip
        uv = np.vstack([np.column_stack([u.ravel(), v.ravel()]), border])
        o, d = cam.water_rays(uv)
        rng = np.random.default_rng(3)
        for r in (0.3, 1.0, 3.0):
            back = cam.project(o + (r * rng.uniform(0.8, 1.2, len(uv)))[:, None] * d)
            assert np.max(np.abs(back - uv)) < 1e-6
