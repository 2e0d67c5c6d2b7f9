"""Cylinder axis from back-projected limb planes with a known radius (DESIGN.md section 3).

A limb (long contour) of the pipe in an undistorted image back-projects to a plane through that
camera's centre, tangent to the cylinder. A plane is (4,) [n; d] with |n| = 1, in `cam`, signed
so that the pipe is on its positive side: every axis point X has n . X + d = +r. Each plane thus
gives two equations on the axis line {p + s u}: the offset n . p + d - r = 0 [m] and the tilt
n . u = 0.

Noise model: each plane's normal is perturbed by a small rotation about its pivot c (the camera
centre it was back-projected through), isotropic with standard deviation `sigma_rad` / sqrt(w).
The offset and tilt residuals of plane i then have the (2, 2) covariance
sigma_i^2 [[a^T P a, a^T P u], [a^T P u, u^T P u]], a = p - c, P = I - n n^T, which whitens the
robust (Huber) Gauss-Newton refinement and gives the axis covariance.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from pipevision.errors import ArgumentError, DegenerateGeometry
from pipevision.transforms import check_T
from pipevision.vision.pose.axis_basis import perpendicular_basis
from pipevision.vision.pose.axis_kernel import fitted_axis

_MIN_NORMAL_SPREAD = 1e-9  # sqrt(lambda_1 / trace): below it the planes share one normal


@dataclass(frozen=True)
class Axis:
    """A fitted cylinder axis in `cam`; `point` is the axis point closest to `reference`."""

    point: np.ndarray  # (3,) [m] axis point closest to the reference (default: cam origin)
    direction: np.ndarray  # (3,) unit; sign arbitrary (largest |component| made positive)
    cov: np.ndarray  # (6, 6) covariance of [point; direction] [m^2, m, 1] (rank 4)
    residuals: np.ndarray  # (k,) offset residuals n . p + d - r [m]
    tilt_residuals: np.ndarray  # (k,) n . direction [rad]
    weights: np.ndarray  # (k,) final robust weights in [0, 1] (1 = inlier)
    chi2: float  # sum of squared whitened residuals (with the robust weights)
    dof: int  # 2 k - 4
    radius: float  # the radius the fit used [m]
    radius_fit: float | None  # radius estimated with r free [m]; None when not observable
    radius_sigma: float | None  # its predicted standard deviation [m]
    radius_note: str  # "ok", or why radius_fit is None
    n_planes: int
    cameras_used: str  # "both", "left", "right" or "unknown" (no centres given)
    method: str  # "known-radius, huber" or "known-radius, least-squares"
    reference: np.ndarray  # (3,) [m] the point `point` is closest to

    @property
    def rms_m(self) -> float:
        """RMS of the planes' offsets from the axis [m] (the pipeline's axis test)."""
        return float(np.sqrt(np.mean(self.residuals**2)))

    @property
    def cov_point(self) -> np.ndarray:
        """(3, 3) covariance of `point` [m^2]."""
        return self.cov[:3, :3]

    @property
    def cov_dir(self) -> np.ndarray:
        """(3, 3) covariance of `direction` (rank 2, orthogonal to it)."""
        return self.cov[3:, 3:]

    def point_at(self, X_cam: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """The axis point closest to X_cam (3,) [m] and its (3, 3) covariance [m^2]."""
        s = float((np.asarray(X_cam, float) - self.point) @ self.direction)
        J = np.hstack([np.eye(3), s * np.eye(3)])
        return self.point + s * self.direction, J @ self.cov @ J.T


def transform_plane(T_a_b: npt.ArrayLike, plane_b: npt.ArrayLike) -> np.ndarray:
    """Express a (4,) plane [n; d] given in frame b in frame a (e.g. T_cam_right, right plane)."""
    T = np.asarray(T_a_b, float)
    plane_b = np.asarray(plane_b, float).reshape(4)
    n_a = T[:3, :3] @ plane_b[:3]
    return np.append(n_a, plane_b[3] - n_a @ T[:3, 3])


def plane_from_line(
    line: npt.ArrayLike, K: npt.ArrayLike, T_cam_camX: npt.ArrayLike | None = None
) -> np.ndarray:
    """The (4,) plane in `cam` of an image line of camera X (its own K, undistorted pixels).

    Args:
        line: (3,) line (a, b, c) in camera X's undistorted pixel frame, signed with the pipe on
            its positive side (a u + b v + c > 0 inside the pipe's image).
        K: (3, 3) intrinsic matrix of camera X [px].
        T_cam_camX: (4, 4) pose of camera X in `cam`: identity for the left camera,
            T_cam_right = invert_T(rig.T_right_left) for the right one.

    Returns:
        [n; d], |n| = 1, through camera X's centre, with the pipe on its positive side.
    """
    n = np.asarray(K, float).reshape(3, 3).T @ np.asarray(line, float).reshape(3)
    norm = np.linalg.norm(n)
    if norm == 0:
        raise DegenerateGeometry(f"K^T l is zero for line {np.asarray(line)!r}: K is singular")
    plane = np.append(n / norm, 0.0)
    if T_cam_camX is None:
        return plane
    return transform_plane(check_T(T_cam_camX, "T_cam_camX"), plane)


def tangent_planes(
    axis_point: npt.ArrayLike, axis_dir: npt.ArrayLike, radius: float, camera_centre: npt.ArrayLike
) -> np.ndarray:
    """The (2, 4) exact limb planes of a cylinder seen from a camera centre, in its frame.

    Both planes pass through `camera_centre`, are tangent to the cylinder of `radius` [m] about
    the line {axis_point + s axis_dir}, and have the cylinder on their positive side. Row 0 has
    its normal turned positively about `axis_dir` from the camera-to-axis direction, row 1
    negatively. Raises DegenerateGeometry when the centre is inside the cylinder.
    """
    p = np.asarray(axis_point, float).reshape(3)
    u = np.asarray(axis_dir, float).reshape(3)
    u = u / np.linalg.norm(u)
    c = np.asarray(camera_centre, float).reshape(3)
    w = c - p
    w = w - (w @ u) * u
    D = float(np.linalg.norm(w))
    if D <= radius:
        raise DegenerateGeometry(
            f"camera centre is {D:.3g} m from the axis, inside the radius {radius} m"
        )
    e1 = w / D
    e2 = np.cross(u, e1)
    cos_phi, sin_phi = -radius / D, np.sqrt(1.0 - (radius / D) ** 2)
    normals = np.array([cos_phi * e1 + sin_phi * e2, cos_phi * e1 - sin_phi * e2])
    return np.column_stack([normals, -normals @ c])


def fit_axis(
    planes: npt.ArrayLike,
    radius: float,
    *,
    centres: npt.ArrayLike | None = None,
    weights: npt.ArrayLike | None = None,
    sigma_rad: float = 1e-3,
    normal_covs: npt.ArrayLike | None = None,
    reference: npt.ArrayLike | None = None,
    robust: str = "huber",
    huber_k: float = 2.0,
    max_iter: int = 20,
    radius_vif_max: float = 1e3,
    refit_radius: bool = True,
) -> Axis | None:
    """Fit the axis of a cylinder of known radius to k >= 2 tangent planes.

    Direction: eigenvector of the smallest eigenvalue of sum w n n^T; point: weighted least
    squares of n . p + d = r orthogonal to it. Both are then refined together by Gauss-Newton on
    the whitened (offset, tilt) residuals, with Huber weights (IRLS) when robust="huber". Two
    planes of one camera determine the axis exactly (dof 0). The radius is then re-estimated
    with r free; it is reported only when observable (needs two viewpoints not aligned with the
    axis): None with a reason when the variance inflation of r exceeds `radius_vif_max` (the
    pipe near parallel to the baseline, or one camera only).

    Args:
        planes: (k, 4) planes [n; d] in `cam`, pipe on the positive side.
        radius: known pipe radius r [m].
        centres: (k, 3) pivot (camera centre, in `cam`) of each plane [m]; None: all at the
            `cam` origin (exact for left-camera planes) and `cameras_used` = "unknown".
        weights: (k,) relative confidences (information multipliers); default all 1.
        sigma_rad: standard deviation of a weight-1 plane's normal [rad] (~ sigma_px / f).
        normal_covs: (k, 3, 3) each plane's own normal covariance [rad^2] (rank 2, orthogonal
            to its normal; `plane_noise.plane_normal_cov` from its line's fit), divided by
            `weights`; replaces the isotropic `sigma_rad`.
        reference: (3,) point [m] the returned axis point is closest to; default the origin.
        robust: "huber" or "none".
        huber_k: Huber threshold on each plane's whitened residual norm [sigma].
        max_iter: Gauss-Newton iterations at most.
        radius_vif_max: largest accepted variance inflation factor of the free radius.
        refit_radius: re-estimate the radius with r free (False: `radius_fit` None, its note
            says it was not re-fitted; the tracking mode's frames skip it).

    Returns:
        The Axis, or None when the planes do not define one: all normals parallel, or a
        degenerate fit (a plane's pivot on the cylinder: its residuals have no covariance).
    """
    P = np.asarray(planes, float)
    if P.ndim != 2 or P.shape[1] != 4 or P.shape[0] < 2 or not np.isfinite(P).all():
        raise ArgumentError(f"planes must be a finite (k, 4) array with k >= 2, got {P.shape}")
    if not radius > 0:
        raise ArgumentError(f"radius must be > 0 [m], got {radius}")
    if robust not in ("huber", "none"):
        raise ArgumentError(f"robust must be 'huber' or 'none', got {robust!r}")
    k = P.shape[0]
    norms = np.linalg.norm(P[:, :3], axis=1)
    if (norms == 0).any():
        raise ArgumentError("a plane has a zero normal")
    P = P / norms[:, None]
    N, dd = P[:, :3], P[:, 3]
    w = np.ones(k) if weights is None else np.asarray(weights, float).reshape(k)
    if (w < 0).any() or not (w > 0).any():
        raise ArgumentError("weights must be >= 0 and not all zero")
    C = np.zeros((k, 3)) if centres is None else np.asarray(centres, float).reshape(k, 3)
    ref = np.zeros(3) if reference is None else np.asarray(reference, float).reshape(3)

    # the closed-form start (direction: the eigenvector; point: least squares), then the
    # robust Gauss-Newton and the covariance, compiled (axis_kernel: the numpy helpers below
    # are its arithmetic)
    if normal_covs is None:
        S = isotropic_shapes(N)
    else:
        S, sigma_rad = np.asarray(normal_covs, float).reshape(k, 3, 3), 1.0
    N, dd, C, w, S = (np.ascontiguousarray(a) for a in (N, dd, C, w, S))
    huber = robust == "huber"  # floats and ints: one compiled signature
    args = (float(radius), float(sigma_rad), ref, huber, float(huber_k), int(max_iter), S)
    try:
        ok, p, u, omega, chi2, cov, d, off, tilt = fitted_axis(
            N, dd, C, w, *args, _MIN_NORMAL_SPREAD
        )
    except np.linalg.LinAlgError:  # a pivot on the cylinder, a singular step: no axis
        return None
    if not ok:  # the normals' spread below _MIN_NORMAL_SPREAD
        return None
    r_fit, r_sigma, note = (
        _free_radius(N, dd, C, p, u, radius, w, omega, sigma_rad, radius_vif_max, S)
        if refit_radius
        else (None, None, "not re-fitted (tracked frame)")
    )
    return Axis(
        point=p,
        direction=d,
        cov=cov,
        residuals=off,
        tilt_residuals=tilt,
        weights=omega,
        chi2=chi2,
        dof=2 * k - 4,
        radius=float(radius),
        radius_fit=r_fit,
        radius_sigma=r_sigma,
        radius_note=note,
        n_planes=k,
        cameras_used=_cameras_used(C, centres is None, N, dd),
        method="known-radius, " + ("huber" if robust == "huber" else "least-squares"),
        reference=ref,
    )


def isotropic_shapes(N: np.ndarray) -> np.ndarray:
    """(k, 3, 3) I - n n^T of (k, 3) unit normals: an isotropic normal noise's shape."""
    return np.eye(3)[None] - N[:, :, None] * N[:, None, :]


def _whitened(
    N: np.ndarray,
    dd: np.ndarray,
    C: np.ndarray,
    p: np.ndarray,
    u: np.ndarray,
    radius: float,
    w: np.ndarray,
    sigma: float,
    S: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Whitened (k, 2) residuals [offset, tilt] and the (k, 2, 2) whitening matrices.

    S (k, 3, 3): each normal's covariance shape, scaled by sigma^2 / w (None: I - n n^T).
    """
    a = p - C
    nu = N @ u
    Sn = isotropic_shapes(N) if S is None else S
    Sa, Su = np.einsum("kij,kj->ki", Sn, a), Sn @ u
    s_aa, s_au, s_uu = np.sum(a * Sa, axis=1), Sa @ u, Su @ u  # a^T S a, a^T S u, u^T S u
    var = sigma**2 / np.maximum(w, 1e-300)
    # the 2x2 covariance per plane, its Cholesky factor l and L = l^-1 in closed form
    c00 = s_aa * var * (1.0 + 1e-12)  # keeps it positive definite when P a is parallel to P u
    c01, c11 = s_au * var, s_uu * var
    if not np.all(c00 > 0.0):  # (NaN too) a pivot on the cylinder: no offset variance
        raise np.linalg.LinAlgError("a plane's 2x2 covariance is not positive definite")
    l00 = np.sqrt(c00)
    l10 = c01 / l00
    d11 = c11 - l10 * l10
    if not np.all(d11 > 0.0):
        raise np.linalg.LinAlgError("a plane's 2x2 covariance is not positive definite")
    l11 = np.sqrt(d11)
    L = np.zeros((len(dd), 2, 2))
    L[:, 0, 0] = 1.0 / l00
    L[:, 1, 0] = -l10 / (l00 * l11)
    L[:, 1, 1] = 1.0 / l11
    r0 = N @ p + dd - radius
    e = np.column_stack([L[:, 0, 0] * r0, L[:, 1, 0] * r0 + L[:, 1, 1] * nu])
    return e, L


def _jacobian(A: np.ndarray, L: np.ndarray) -> np.ndarray:
    """(k, 2, 4) whitened Jacobian of [offset, tilt] w.r.t. [beta (2), alpha (2)]."""
    J = np.zeros((len(A), 2, 4))
    J[:, 0, :2] = L[:, 0, 0, None] * A  # L is lower triangular
    J[:, 1, :2] = L[:, 1, 0, None] * A
    J[:, 1, 2:] = L[:, 1, 1, None] * A
    return J


def _free_radius(
    N: np.ndarray,
    dd: np.ndarray,
    C: np.ndarray,
    p: np.ndarray,
    u: np.ndarray,
    radius: float,
    w: np.ndarray,
    omega: np.ndarray,
    sigma: float,
    vif_max: float,
    S: np.ndarray | None = None,
) -> tuple[float | None, float | None, str]:
    """Re-fit with the radius free: (radius [m], its sigma [m], note) or (None, None, reason)."""
    if len(dd) < 3:
        return None, None, f"{len(dd)} planes: the radius needs >= 3 (two viewpoints)"
    r = radius
    for _ in range(10):
        B = perpendicular_basis(u)
        try:
            e, L = _whitened(N, dd, C, p, u, r, w, sigma, S)
        except np.linalg.LinAlgError:  # an iterate with a pivot on the cylinder (fit_axis)
            return None, None, "the radius re-fit reached a degenerate axis (a pivot on it)"
        J = np.zeros((len(dd), 2, 5))
        J[:, :, :4] = _jacobian(N @ B, L)
        J[:, :, 4] = -L[:, :, 0]  # d offset / d r = -1
        H = np.einsum("kia,kib,k->ab", J, J, omega)
        d = np.sqrt(np.diag(H))
        Hn = H / np.outer(d, d)
        if np.linalg.cond(Hn) > 1e15:
            return None, None, "the radius is not observable: all planes share one viewpoint"
        Hn_inv = np.linalg.inv(Hn)
        vif = float(Hn_inv[4, 4])
        if vif > vif_max:
            return (
                None,
                None,
                (
                    f"the radius is ill-conditioned (variance inflation {vif:.3g} > "
                    f"{vif_max:.3g}): the pipe is near parallel to the baseline, or one viewpoint"
                ),
            )
        step = -(Hn_inv @ (np.einsum("kia,ki,k->a", J, e, omega) / d)) / d
        u = u + B @ step[2:4]
        u /= np.linalg.norm(u)
        p = p + B @ step[:2]
        r += float(step[4])
        if np.linalg.norm(step) < 1e-13:
            break
    return r, float(np.sqrt(Hn_inv[4, 4] / H[4, 4])), "ok"


def _cameras_used(C: np.ndarray, unknown: bool, N: np.ndarray, dd: np.ndarray) -> str:
    if unknown:
        return "left" if np.all(np.abs(dd) < 1e-9) else "unknown"
    pivots = np.round(C, 6)
    if np.any(pivots != pivots[0]):  # more than one distinct pivot (np.unique costs ~40 us)
        return "both"
    return "left" if np.linalg.norm(pivots[0]) < 1e-6 else "right"
