"""CameraModel: projection against OpenCV, exact inverse, rays, scaling, lines and planes."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from pipevision.camera import (
    DISTORTION_MODELS,
    CameraModel,
    back_project_line,
    line_distance,
    line_through_points,
    normalize_line,
)
from pipevision.errors import CalibrationError
from pipevision.lens import radial_tangential
from pipevision.transforms import make_T, rot_x, rot_y, rot_z

W, H = 1292, 964
K_LEFT = np.array([[1150.0, 0.0, 648.4], [0.0, 1149.2, 479.1], [0.0, 0.0, 1.0]])
# One camera per model, each with distortion well above the simulated rig's, tangential terms
# included, and still invertible over the whole image.
D_BY_MODEL = {
    "plumb_bob": [-0.18, 0.09, 0.0012, -0.0009, -0.02],
    "rational_polynomial": [-0.3, 0.12, 0.001, -0.0005, -0.02, 0.05, 0.01, 0.002],
    "equidistant": [-0.05, 0.02, -0.01, 0.002],
}


def make_camera(model: str, width: int = W, height: int = H) -> CameraModel:
    return CameraModel(W, H, K_LEFT, np.array(D_BY_MODEL[model]), model, model).resized(
        width, height
    )


def image_pixels(cam: CameraModel, n: int = 4000, seed: int = 0) -> np.ndarray:
    """Seeded pixels filling the image, plus its 4 outer corners and the 4 edge midpoints."""
    rng = np.random.default_rng(seed)
    u0, v0, u1, v1 = -0.5, -0.5, cam.width - 0.5, cam.height - 0.5
    uv = np.column_stack([rng.uniform(u0, u1, n), rng.uniform(v0, v1, n)])
    um, vm = (u0 + u1) / 2, (v0 + v1) / 2
    edges = [[u0, v0], [u1, v0], [u0, v1], [u1, v1], [um, v0], [um, v1], [u0, vm], [u1, vm]]
    return np.vstack([uv, edges])


def points_in_view(cam: CameraModel, n: int = 500, seed: int = 1) -> np.ndarray:
    """(N, 3) points that project inside the image, at 0.3-6 m."""
    rng = np.random.default_rng(seed)
    rays = cam.unproject(image_pixels(cam, n, seed))
    return rays * rng.uniform(0.3, 6.0, (rays.shape[0], 1))


@pytest.mark.parametrize("model", DISTORTION_MODELS)
def test_unproject_then_project_returns_pixel_over_whole_image(model: str) -> None:
    cam = make_camera(model)
    uv = image_pixels(cam)
    rays = cam.unproject(uv)
    assert np.all(np.isfinite(rays)) and np.all(rays[:, 2] == 1.0)
    depth = np.random.default_rng(2).uniform(0.2, 10.0, (uv.shape[0], 1))
    err = np.abs(cam.project(rays * depth) - uv).max()
    assert err < 1e-6, f"{model}: max round-trip error {err} px"


@pytest.mark.parametrize("model", DISTORTION_MODELS)
def test_normalize_inverts_distort(model: str) -> None:
    cam = make_camera(model)
    P = points_in_view(cam)
    xy = P[:, :2] / P[:, 2:]
    assert np.abs(cam.normalize(cam.project(P)) - xy).max() < 1e-12


@pytest.mark.parametrize("model", DISTORTION_MODELS)
def test_project_matches_opencv(model: str) -> None:
    cam = make_camera(model)
    rng = np.random.default_rng(3)
    T_cam_obj = make_T(rot_x(0.1) @ rot_y(-0.2) @ rot_z(0.3), np.array([0.05, -0.1, 0.4]))
    P_cam = points_in_view(cam, seed=4)
    P_obj = (P_cam - T_cam_obj[:3, 3]) @ T_cam_obj[:3, :3]
    rvec = cv2.Rodrigues(T_cam_obj[:3, :3])[0]
    tvec = T_cam_obj[:3, 3].copy()
    if model == "equidistant":
        ref, _ = cv2.fisheye.projectPoints(P_obj[:, None, :], rvec, tvec, cam.K, cam.D)
    else:
        ref, _ = cv2.projectPoints(P_obj, rvec, tvec, cam.K, cam.D)
    err = np.abs(cam.project(P_cam) - ref.reshape(-1, 2)).max()
    assert err < 1e-8, f"{model}: differs from OpenCV by {err} px"
    # and OpenCV's own undistortion, run to convergence, agrees with normalize()
    uv = cam.project(P_cam[rng.permutation(P_cam.shape[0])[:50]])
    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-15)
    if model == "equidistant":
        xy_cv = cv2.fisheye.undistortPoints(uv[:, None, :], cam.K, cam.D, criteria=crit)
    else:
        xy_cv = cv2.undistortPoints(uv[:, None, :], cam.K, cam.D, criteria=crit)
    assert np.abs(cam.normalize(uv) - xy_cv.reshape(-1, 2)).max() < 1e-7


def test_normalize_converges_without_opencv_criteria(monkeypatch: pytest.MonkeyPatch) -> None:
    # OpenCV 4.x's undistortPoints takes no criteria (5 fixed iterations): Newton finishes
    plain = cv2.undistortPoints

    def undistort_points_4x(src: np.ndarray, K: np.ndarray, D: np.ndarray, **kw: object):
        if kw:
            raise TypeError("'criteria' is an invalid keyword argument")
        return plain(src, K, D)

    monkeypatch.setattr(cv2, "undistortPoints", undistort_points_4x)
    cam = make_camera("rational_polynomial")
    uv = image_pixels(cam, 500)
    assert np.abs(cam.project(cam.unproject(uv)) - uv).max() < 1e-9


def test_project_nan_behind_camera() -> None:
    cam = make_camera("plumb_bob")
    uv = cam.project(np.array([[0.1, 0.2, -1.0], [0.0, 0.0, 0.0], [0.1, 0.2, 1.0]]))
    assert np.all(np.isnan(uv[:2])) and np.all(np.isfinite(uv[2]))


def test_radial_tangential_jacobian_matches_finite_differences() -> None:
    rng = np.random.default_rng(5)
    D = np.array(D_BY_MODEL["rational_polynomial"])
    xy = rng.uniform(-0.6, 0.6, (50, 2))
    _, J = radial_tangential(D, xy)
    h = 1e-6
    for j in range(2):
        e = np.zeros(2)
        e[j] = h
        fd = (radial_tangential(D, xy + e)[0] - radial_tangential(D, xy - e)[0]) / (2 * h)
        assert np.abs(J[:, :, j] - fd).max() < 1e-8


@pytest.mark.parametrize("model", DISTORTION_MODELS)
def test_normalize_is_nan_where_distortion_folds_back(model: str) -> None:
    # r (1 - 0.5 r^2) (theta for equidistant) peaks at 0.816 -> 0.544: larger distorted radii
    # have no inverse, and Newton must not return the root beyond the fold
    D = np.zeros(len(D_BY_MODEL[model]))
    D[0] = -0.5
    cam = CameraModel(W, H, K_LEFT, D, model)
    uv = np.array([[cam.cx + 0.5 * cam.fx, cam.cy], [cam.cx + 0.6 * cam.fx, cam.cy]])
    xy = cam.normalize(uv)
    assert np.all(np.isfinite(xy[0])) and np.all(np.isnan(xy[1]))
    assert np.abs(cam.project(cam.unproject(uv[:1])) - uv[:1]).max() < 1e-9


@pytest.mark.parametrize("model", DISTORTION_MODELS)
def test_pixel_rays_project_to_pixel_centres(model: str) -> None:
    cam = make_camera(model, 160, 120)
    rays = cam.pixel_rays()
    assert rays.shape == (120, 160, 3) and rays.dtype == np.float32
    assert not rays.flags.writeable
    u, v = np.meshgrid(np.arange(160.0), np.arange(120.0))
    uv = cam.project(rays.reshape(-1, 3).astype(float))
    err = np.abs(uv - np.column_stack([u.ravel(), v.ravel()])).max()
    assert err < 1e-3, f"{model}: float32 rays off by {err} px"
    # cached: the same array again, also for an equal but separate model
    assert cam.pixel_rays() is rays
    assert make_camera(model, 160, 120).pixel_rays() is rays


def test_scaled_follows_pixel_centre_convention() -> None:
    cam = make_camera("plumb_bob")
    binned = cam.scaled(0.5)
    assert binned.size == (646, 482)
    assert binned.cx == pytest.approx((cam.cx + 0.5) * 0.5 - 0.5)
    P = points_in_view(cam, seed=6)
    assert np.abs(binned.project(P) - ((cam.project(P) + 0.5) * 0.5 - 0.5)).max() < 1e-9
    back = binned.scaled(2.0)
    assert back.size == cam.size and np.allclose(back.K, cam.K, rtol=0, atol=1e-12)


@pytest.mark.parametrize("model", DISTORTION_MODELS)
def test_undistort_maps_sample_the_projection(model: str) -> None:
    cam = make_camera(model, 200, 150)
    K_new = np.array([[110.0, 0.0, 101.0], [0.0, 110.0, 73.0], [0.0, 0.0, 1.0]])
    R = rot_y(0.02) @ rot_x(-0.01)
    map_x, map_y = cam.undistort_maps(R, K_new)
    assert map_x.shape == (150, 200) and map_x.dtype == np.float32
    rng = np.random.default_rng(7)
    uv_new = rng.integers(0, (200, 150), (300, 2))
    rays_new = np.column_stack([uv_new, np.ones(300)]) @ np.linalg.inv(K_new).T
    expected = cam.project(rays_new @ R)  # R^T (x, y, 1): the ray in the raw camera frame
    sampled = np.column_stack(
        [map_x[uv_new[:, 1], uv_new[:, 0]], map_y[uv_new[:, 1], uv_new[:, 0]]]
    )
    assert np.abs(sampled - expected).max() < 1e-3


def test_accepts_four_plumb_bob_coefficients() -> None:
    cam = CameraModel(W, H, K_LEFT, np.array([-0.1, 0.05, 0.001, 0.002]))
    assert cam.D.tolist() == [-0.1, 0.05, 0.001, 0.002, 0.0]
    assert not cam.D.flags.writeable and not cam.K.flags.writeable


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"D": [0.1, 0.2, 0.3]}, "plumb_bob needs 4 or 5 distortion coefficients, got 3"),
        ({"D": [0.0] * 5, "distortion_model": "rational_polynomial"}, "needs 8 .* got 5"),
        ({"D": [0.0] * 5, "distortion_model": "equidistant"}, "needs 4 .* got 5"),
        ({"distortion_model": "fov"}, "unknown distortion_model 'fov'"),
        ({"K": np.eye(3)[:2]}, r"K must be \(3, 3\), got shape \(2, 3\)"),
        ({"K": K_LEFT + [[0, 0.5, 0], [0, 0, 0], [0, 0, 0]]}, "no skew"),
        ({"K": K_LEFT * [[-1], [1], [1]]}, "positive fx and fy"),
        ({"width": 0}, "image size must be positive"),
        ({"D": [np.nan, 0, 0, 0, 0]}, "non-finite"),
    ],
)
def test_invalid_model_raises(kwargs: dict, match: str) -> None:
    args = {"width": W, "height": H, "K": K_LEFT, "D": [0.0] * 5, **kwargs}
    with pytest.raises(CalibrationError, match=match):
        CameraModel(**args)


def test_equal_models_are_equal_and_hash_alike() -> None:
    a, b = make_camera("plumb_bob"), make_camera("plumb_bob")
    assert a == b and hash(a) == hash(b) and a != make_camera("equidistant")


def _random_P(rng: np.random.Generator) -> np.ndarray:
    R = rot_z(rng.uniform(-3, 3)) @ rot_y(rng.uniform(-1, 1)) @ rot_x(rng.uniform(-3, 3))
    return K_LEFT @ np.column_stack([R, rng.uniform(-2, 2, 3)])


def test_back_projected_plane_projects_onto_the_line() -> None:
    rng = np.random.default_rng(8)
    for _ in range(20):
        P = _random_P(rng)
        line = normalize_line(rng.normal(size=3) * [1, 1, 500])
        plane = back_project_line(line, P)
        assert np.linalg.norm(plane[:3]) == pytest.approx(1.0)
        # the camera centre (null space of P) is on the plane
        centre = np.linalg.svd(P)[2][-1]
        assert abs(plane @ centre / centre[3]) < 1e-9
        # random points of the plane project onto the line
        n, d = plane[:3], plane[3]
        X = rng.normal(size=(30, 3)) * 3
        X -= np.outer(X @ n + d, n)
        x = np.column_stack([X, np.ones(30)]) @ P.T
        front = x[:, 2] > 0
        uv = x[front, :2] / x[front, 2:]
        assert np.abs(line_distance(line, uv)).max() < 1e-8
        # the plane's positive side projects to the line's positive side
        Y = X[front] + 0.5 * n
        y = np.column_stack([Y, np.ones(len(Y))]) @ P.T
        ok = y[:, 2] > 0
        assert np.all(line_distance(line, y[ok, :2] / y[ok, 2:]) > 0)


def test_line_through_points() -> None:
    rng = np.random.default_rng(9)
    for _ in range(20):
        uv = rng.uniform(0, 1000, (2, 2))
        line = line_through_points(uv[0], uv[1])
        assert line[0] ** 2 + line[1] ** 2 == pytest.approx(1.0)
        assert np.abs(line_distance(line, uv)).max() < 1e-9
        # the normal is the direction turned +90 deg (x right, y down): (-dy, dx)
        d = (uv[1] - uv[0]) / np.linalg.norm(uv[1] - uv[0])
        assert np.allclose(line[:2], [-d[1], d[0]])
    with pytest.raises(ValueError, match="line at infinity"):
        normalize_line([0.0, 0.0, 1.0])
