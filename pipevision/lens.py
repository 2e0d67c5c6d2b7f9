"""Lens distortion models on normalised image coordinates (x/z, y/z), OpenCV conventions.

- ``plumb_bob`` (OpenCV default, ROS "plumb_bob"): D = (k1, k2, p1, p2, k3).
- ``rational_polynomial`` (OpenCV CALIB_RATIONAL_MODEL): D = (k1, k2, p1, p2, k3, k4, k5, k6).
- ``equidistant`` (cv2.fisheye, Kalibr "equidistant", ROS "equidistant"): D = (k1, k2, k3, k4).

`distort` applies a model (`pipevision.lens_kernel`, compiled: the edge kernels call the same
function), `undistort` inverts it exactly (OpenCV's fixed-point iterations
finished and verified by Newton's method; nan where no inverse exists). `CameraModel` in
`pipevision.camera` wraps these with the intrinsics.
"""

from __future__ import annotations

from functools import lru_cache

import cv2
import numpy as np

DISTORTION_MODELS = ("plumb_bob", "rational_polynomial", "equidistant")
N_COEFFS = {"plumb_bob": 5, "rational_polynomial": 8, "equidistant": 4}  # len(D) per model


def radial_tangential(D: np.ndarray, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """plumb_bob / rational_polynomial distortion of (N, 2) xy and its (N, 2, 2) Jacobian.

    The distortion itself is `pipevision.lens_kernel.distort_point`'s, the edge kernels' too.
    """
    out = _distort_points(D, False, xy)
    k1, k2, p1, p2, k3 = D[:5]
    k4, k5, k6 = D[5:8] if D.size == 8 else (0.0, 0.0, 0.0)
    x, y = xy[:, 0], xy[:, 1]
    r2 = x * x + y * y
    num = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
    den = 1.0 + r2 * (k4 + r2 * (k5 + r2 * k6))
    g = num / den
    # dg / d(r2), then the chain rule through r2 = x^2 + y^2
    dg = (k1 + r2 * (2.0 * k2 + 3.0 * k3 * r2)) / den - num * (
        k4 + r2 * (2.0 * k5 + 3.0 * k6 * r2)
    ) / (den * den)
    J = np.empty((xy.shape[0], 2, 2))
    J[:, 0, 0] = g + 2.0 * x * x * dg + 2.0 * p1 * y + 6.0 * p2 * x
    J[:, 0, 1] = 2.0 * x * y * dg + 2.0 * p1 * x + 2.0 * p2 * y
    J[:, 1, 0] = 2.0 * x * y * dg + 2.0 * p1 * x + 2.0 * p2 * y
    J[:, 1, 1] = g + 2.0 * y * y * dg + 6.0 * p1 * y + 2.0 * p2 * x
    return out, J


def _distort_points(D: np.ndarray, fisheye: bool, xy: np.ndarray) -> np.ndarray:
    # imported on first use: numba loads only where a lens is applied
    from pipevision.lens_kernel import distort_points

    D = np.ascontiguousarray(D, dtype=np.float64)
    return distort_points(D, fisheye, np.ascontiguousarray(xy, dtype=np.float64).reshape(-1, 2))


def _theta_d(D: np.ndarray, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Equidistant distorted angle theta_d(theta) and its derivative d theta_d / d theta."""
    k1, k2, k3, k4 = D
    t2 = theta * theta
    poly = 1.0 + t2 * (k1 + t2 * (k2 + t2 * (k3 + t2 * k4)))
    dpoly = 1.0 + t2 * (3.0 * k1 + t2 * (5.0 * k2 + t2 * (7.0 * k3 + t2 * 9.0 * k4)))
    return theta * poly, dpoly


def distort(model: str, D: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """Distorted normalised coordinates of (N, 2) undistorted ones (nan stays nan)."""
    return _distort_points(D, model == "equidistant", xy)


@lru_cache(maxsize=32)
def _fold_radius(model: str, D_bytes: bytes) -> float:
    """Where the radial mapping first stops increasing: r for pinhole models, theta for fisheye.

    Undistorted points beyond it have no unique inverse (their images fold back onto nearer
    ones); inf when the mapping increases over the whole range searched.
    """
    D = np.frombuffer(D_bytes)
    if model == "equidistant":
        theta = np.linspace(0.0, np.pi / 2, 20001)
        slope = _theta_d(D, theta)[1]
        grid = theta
    else:
        grid = np.linspace(0.0, 20.0, 200001)  # r = 20: 87 deg off axis
        # d(r g(r^2)) / dr = g + 2 r^2 dg/d(r^2): `radial_tangential`'s J[0, 0] on the x axis
        # with the tangential terms dropped (its distorted points are not needed here)
        k1, k2, k3 = D[0], D[1], D[4]
        k4, k5, k6 = D[5:8] if D.size == 8 else (0.0, 0.0, 0.0)
        r2 = grid * grid
        num = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
        den = 1.0 + r2 * (k4 + r2 * (k5 + r2 * k6))
        dg = (k1 + r2 * (2.0 * k2 + 3.0 * k3 * r2)) / den - num * (
            k4 + r2 * (2.0 * k5 + 3.0 * k6 * r2)
        ) / (den * den)
        slope = num / den + 2.0 * r2 * dg
    bad = np.flatnonzero(~(slope > 0))
    return float(grid[bad[0]]) if bad.size else np.inf


_NEWTON_ITERATIONS = 40
_CV_CRITERIA = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 20, 1e-15)
_NEWTON_TOL = 1e-14  # |distort(xy) - xy_d| to reach [normalised]; x 1150 px ~ 1e-11 px


def undistort(model: str, D: np.ndarray, xy_d: np.ndarray) -> np.ndarray:
    """Invert the distortion of (N, 2) distorted normalised coordinates by Newton iterations.

    Only the branch inside the fold radius (where the radial mapping still increases, and
    theta < pi/2 for equidistant) is a valid inverse; points without one come back as nan.
    """
    if model == "equidistant":
        return _undistort_equidistant(D, xy_d)
    # OpenCV's fixed-point iterations (C++, fast) usually converge already; Newton then only
    # verifies (and finishes where they did not). Where that start is bad, start again from
    # the distorted point.
    finite = np.all(np.isfinite(xy_d), axis=1)
    start = xy_d.copy()
    if finite.any():
        start[finite] = _opencv_undistort(xy_d[finite], D)
    r_fold = _fold_radius(model, D.tobytes())
    xy, ok = _newton_radial_tangential(D, xy_d, start, r_fold)
    retry = finite & ~ok
    if retry.any():
        xy[retry], ok[retry] = _newton_radial_tangential(D, xy_d[retry], xy_d[retry], r_fold)
    xy[~ok] = np.nan
    return xy


def _opencv_undistort(xy_d: np.ndarray, D: np.ndarray) -> np.ndarray:
    src = np.ascontiguousarray(xy_d).reshape(-1, 1, 2)
    try:
        out = cv2.undistortPoints(src, np.eye(3), D, criteria=_CV_CRITERIA)
    except (TypeError, cv2.error):  # OpenCV 4.x: no criteria, 5 iterations; Newton finishes
        out = cv2.undistortPoints(src, np.eye(3), D)
    return out.reshape(-1, 2)


def _newton_radial_tangential(
    D: np.ndarray, xy_d: np.ndarray, start: np.ndarray, r_fold: float
) -> tuple[np.ndarray, np.ndarray]:
    """Newton-solve distort(xy) = xy_d from `start`; returns xy and a (N,) valid flag.

    Valid: converged, inside the fold radius and with a positive Jacobian determinant.
    """
    xy = start.copy()
    ok = np.zeros(xy.shape[0], dtype=bool)
    active = np.all(np.isfinite(xy), axis=1)
    for _ in range(_NEWTON_ITERATIONS):
        if not active.any():
            break
        idx = np.flatnonzero(active)
        f, J = radial_tangential(D, xy[idx])
        res = f - xy_d[idx]
        det = J[:, 0, 0] * J[:, 1, 1] - J[:, 0, 1] * J[:, 1, 0]
        with np.errstate(invalid="ignore"):
            # relative beyond |xy_d| = 1, where round-off in r^6 grows
            tol = _NEWTON_TOL * np.maximum(1.0, np.max(np.abs(xy_d[idx]), axis=1))
            converged = np.max(np.abs(res), axis=1) < tol
        inside = np.hypot(xy[idx, 0], xy[idx, 1]) < r_fold
        ok[idx[converged & (det > 0) & inside]] = True
        active[idx[converged]] = False
        go = ~converged
        idx, res, J, det = idx[go], res[go], J[go], det[go]
        with np.errstate(invalid="ignore", divide="ignore"):
            xy[idx, 0] -= (J[:, 1, 1] * res[:, 0] - J[:, 0, 1] * res[:, 1]) / det
            xy[idx, 1] -= (-J[:, 1, 0] * res[:, 0] + J[:, 0, 0] * res[:, 1]) / det
        active[idx[~np.all(np.isfinite(xy[idx]), axis=1)]] = False
    return xy, ok


def _undistort_equidistant(D: np.ndarray, xy_d: np.ndarray) -> np.ndarray:
    """Invert the equidistant model: solve theta_d(theta) = |xy_d|, then r = tan(theta)."""
    r_d = np.hypot(xy_d[:, 0], xy_d[:, 1])
    theta = np.minimum(r_d, 1.5)
    active = np.isfinite(theta)
    for _ in range(_NEWTON_ITERATIONS):
        if not active.any():
            break
        idx = np.flatnonzero(active)
        td, dtd = _theta_d(D, theta[idx])
        res = td - r_d[idx]
        with np.errstate(invalid="ignore"):
            converged = ~(np.abs(res) >= _NEWTON_TOL)  # nan stops too
        active[idx[converged]] = False
        with np.errstate(invalid="ignore", divide="ignore"):
            theta[idx[~converged]] -= res[~converged] / dtd[~converged]
    td, _ = _theta_d(D, theta)
    theta_fold = min(_fold_radius("equidistant", D.tobytes()), np.pi / 2)
    with np.errstate(invalid="ignore"):
        bad = ~(np.abs(td - r_d) < _NEWTON_TOL) | ~(theta >= 0) | ~(theta < theta_fold)
    with np.errstate(invalid="ignore", divide="ignore"):
        scale = np.where(r_d > 1e-15, np.tan(theta) / r_d, 1.0)
    xy = xy_d * scale[:, None]
    xy[bad] = np.nan
    return xy
