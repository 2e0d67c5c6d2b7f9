"""One distortion model: the camera code and the edge kernels apply the same function, OpenCV's."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from pipevision import lens
from pipevision.vision.edges import band_kernels as bk

FX, FY, CX, CY = 1150.0, 1148.0, 646.0, 482.0
K = np.array([[FX, 0.0, CX], [0.0, FY, CY], [0.0, 0.0, 1.0]])
MODELS = {
    "plumb_bob": np.array([-0.28, 0.09, 1e-3, -5e-4, -0.012]),
    "rational_polynomial": np.array([-0.3, 0.1, 1e-3, -5e-4, -0.01, 0.02, 0.003, -0.001]),
    "equidistant": np.array([-0.01, 0.003, -0.002, 0.0005]),
}


def _points(n: int = 4000) -> np.ndarray:
    """(n, 2) normalised points up to |xy| = 0.9 (42 deg off the axis), the centre included."""
    rng = np.random.default_rng(0)
    r = 0.9 * np.sqrt(rng.uniform(0.0, 1.0, n))
    a = rng.uniform(-np.pi, np.pi, n)
    xy = np.column_stack([r * np.cos(a), r * np.sin(a)])
    xy[:3] = [[0.0, 0.0], [1e-16, 0.0], [1e-8, -1e-8]]
    return xy


def _opencv_px(model: str, D: np.ndarray, xy: np.ndarray) -> np.ndarray:
    P = np.column_stack([xy, np.ones(len(xy))]).reshape(-1, 1, 3)
    rt = (np.zeros(3), np.zeros(3))
    if model == "equidistant":
        return cv2.fisheye.projectPoints(P, *rt, K, D)[0].reshape(-1, 2)
    return cv2.projectPoints(P, *rt, K, D)[0].reshape(-1, 2)


@pytest.mark.parametrize("model", list(MODELS))
def test_the_camera_code_and_the_kernels_distort_as_opencv_does(model):
    D = MODELS[model]
    xy = _points()
    ref = _opencv_px(model, D, xy)  # the independent reference
    xd = lens.distort(model, D, xy)
    camera_px = np.column_stack([FX * xd[:, 0] + CX, FY * xd[:, 1] + CY])
    uv = np.column_stack([FX * xy[:, 0] + CX, FY * xy[:, 1] + CY])
    kernel_px = bk.distort(bk.Lens(FX, FY, CX, CY, D.copy(), model == "equidistant"), uv)
    assert np.abs(camera_px - ref).max() < 1e-12
    assert np.abs(kernel_px - ref).max() < 1e-12
    # one function: the normalised results agree bitwise
    back = np.column_stack([(kernel_px[:, 0] - CX) / FX, (kernel_px[:, 1] - CY) / FY])
    assert np.abs(back - xd).max() < 1e-15


def test_nan_stays_nan_and_the_jacobian_is_the_derivative():
    D = MODELS["rational_polynomial"]
    out = lens.distort("plumb_bob", MODELS["plumb_bob"], np.array([[np.nan, 0.1], [0.1, 0.2]]))
    assert np.isnan(out[0]).all() and np.isfinite(out[1]).all()
    xy = _points(50)[3:]
    f, J = lens.radial_tangential(D, xy)
    h = 1e-7
    for k in range(2):
        step = np.zeros(2)
        step[k] = h
        num = lens.radial_tangential(D, xy + step)[0] - lens.radial_tangential(D, xy - step)[0]
        assert np.allclose(J[:, :, k], num / (2 * h), atol=1e-7)
    assert np.array_equal(f, lens.distort("rational_polynomial", D, xy))


@pytest.mark.parametrize("model", ["plumb_bob", "rational_polynomial"])
def test_the_fold_radius_is_where_the_radial_slope_first_stops_rising(model):
    """`lens._fold_radius` (its slope in closed form) against the slope of OpenCV's own
    projection along the x axis, tangential terms dropped, and the first grid point where
    `radial_tangential`'s Jacobian stops rising."""
    for k1 in (-0.28, -0.6, 0.1):
        D = MODELS[model].copy()
        D[0], D[2], D[3] = k1, 0.0, 0.0
        r_fold = lens._fold_radius(model, D.tobytes())
        grid = np.linspace(0.0, 20.0, 200001)
        J = lens.radial_tangential(D, np.column_stack([grid, np.zeros_like(grid)]))[1]
        bad = np.flatnonzero(~(J[:, 0, 0] > 0))
        assert r_fold == (grid[bad[0]] if bad.size else np.inf)
        if np.isfinite(r_fold):  # OpenCV's image of x just inside and beyond the fold
            u = _opencv_px(model, D, np.array([[r_fold - 2e-3, 0.0], [r_fold - 1e-3, 0.0]]))
            assert u[1, 0] > u[0, 0]
            u = _opencv_px(model, D, np.array([[r_fold + 1e-3, 0.0], [r_fold + 2e-3, 0.0]]))
            assert u[1, 0] <= u[0, 0]
