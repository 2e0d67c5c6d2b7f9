"""The axis fit's Gauss-Newton iterations, compiled (numba).

`fit_axis` (`pipevision.vision.pose.cylinder`) refines the closed-form axis by a robust
(Huber, IRLS) Gauss-Newton on the whitened offset and tilt residuals of its k planes. With
k = 2..4 planes each iteration is a few dozen operations on 4x4 and 2x2 matrices, which numpy
spends ~0.15 ms of call overhead on; `refine_axis` runs the whole loop in one compiled call
(~0.7 ms -> ~0.02 ms per fit). The arithmetic is that of `cylinder._whitened`,
`cylinder._jacobian` and `axis_basis.perpendicular_basis` (the 2x2 covariance's Cholesky
factor inverted in closed form); `tests/test_cylinder.py` checks the compiled loop against the
same loop written with those numpy functions. `fitted_axis` adds the closed-form start before
it and the covariance after it (~60 us of numpy calls on a tracked pair's 4 planes), with
numpy's operations in numpy's order: `tests/test_compiled_axis.py` checks them equal.
"""

from __future__ import annotations

import numpy as np
from numba import njit

_EPS = float(np.finfo(np.float64).eps)  # (np.linalg.lstsq's rcond=None: eps max(M, N))


@njit(cache=True, nogil=True)
def basis(u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(b1, b2), orthonormal, orthogonal to a unit u, b1 x b2 = u (as perpendicular_basis)."""
    x, y, z = u[0], u[1], u[2]
    ax, ay, az = abs(x), abs(y), abs(z)
    b1 = np.empty(3)
    if ax <= ay and ax <= az:  # np.argmin's first minimum
        b1[0], b1[1], b1[2] = 0.0, z, -y
    elif ay <= az:
        b1[0], b1[1], b1[2] = -z, 0.0, x
    else:
        b1[0], b1[1], b1[2] = y, -x, 0.0
    b1 /= np.sqrt(b1[0] * b1[0] + b1[1] * b1[1] + b1[2] * b1[2])
    b2 = np.empty(3)
    b2[0] = y * b1[2] - z * b1[1]
    b2[1] = z * b1[0] - x * b1[2]
    b2[2] = x * b1[1] - y * b1[0]
    return b1, b2


@njit(cache=True, nogil=True)
def _whiten(
    N: np.ndarray, dd: np.ndarray, C: np.ndarray, w: np.ndarray, radius: float, sigma: float,
    p: np.ndarray, u: np.ndarray, b1: np.ndarray, b2: np.ndarray, e: np.ndarray, J: np.ndarray,
    S: np.ndarray,
) -> None:  # fmt: skip
    """Whitened residuals e (k, 2) and Jacobian J (k, 2, 4) at (p, u), written in place.

    The arithmetic of `cylinder._whitened` and `cylinder._jacobian`; S (k, 3, 3) is each
    normal's covariance shape (I - n n^T when isotropic), scaled by sigma^2 / w.
    """
    for i in range(N.shape[0]):
        ax, ay, az = p[0] - C[i, 0], p[1] - C[i, 1], p[2] - C[i, 2]
        n0, n1, n2 = N[i, 0], N[i, 1], N[i, 2]
        nu = n0 * u[0] + n1 * u[1] + n2 * u[2]
        Sa0 = S[i, 0, 0] * ax + S[i, 0, 1] * ay + S[i, 0, 2] * az
        Sa1 = S[i, 1, 0] * ax + S[i, 1, 1] * ay + S[i, 1, 2] * az
        Sa2 = S[i, 2, 0] * ax + S[i, 2, 1] * ay + S[i, 2, 2] * az
        Su0 = S[i, 0, 0] * u[0] + S[i, 0, 1] * u[1] + S[i, 0, 2] * u[2]
        Su1 = S[i, 1, 0] * u[0] + S[i, 1, 1] * u[1] + S[i, 1, 2] * u[2]
        Su2 = S[i, 2, 0] * u[0] + S[i, 2, 1] * u[1] + S[i, 2, 2] * u[2]
        s_aa = ax * Sa0 + ay * Sa1 + az * Sa2
        s_au = u[0] * Sa0 + u[1] * Sa1 + u[2] * Sa2
        s_uu = u[0] * Su0 + u[1] * Su1 + u[2] * Su2
        var = sigma * sigma / max(w[i], 1e-300)
        c00 = s_aa * var * (1.0 + 1e-12)
        c01, c11 = s_au * var, s_uu * var
        l00 = np.sqrt(c00) if c00 > 0.0 else 0.0
        l10 = c01 / l00 if l00 > 0.0 else 0.0
        d11 = c11 - l10 * l10
        if not (l00 > 0.0 and d11 > 0.0):  # (NaN too) as np.linalg.cholesky raises
            raise np.linalg.LinAlgError("a plane's 2x2 covariance is not positive definite")
        l11 = np.sqrt(d11)
        L00, L10, L11 = 1.0 / l00, -l10 / (l00 * l11), 1.0 / l11
        r0 = n0 * p[0] + n1 * p[1] + n2 * p[2] + dd[i] - radius
        e[i, 0] = L00 * r0
        e[i, 1] = L10 * r0 + L11 * nu
        A0 = n0 * b1[0] + n1 * b1[1] + n2 * b1[2]
        A1 = n0 * b2[0] + n1 * b2[1] + n2 * b2[2]
        J[i, 0, 0], J[i, 0, 1], J[i, 0, 2], J[i, 0, 3] = L00 * A0, L00 * A1, 0.0, 0.0
        J[i, 1, 0], J[i, 1, 1] = L10 * A0, L10 * A1
        J[i, 1, 2], J[i, 1, 3] = L11 * A0, L11 * A1


@njit(cache=True, nogil=True)
def _normal_equations(
    J: np.ndarray, e: np.ndarray, omega: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(H (4, 4), g (4,)): the weighted sums of J^T J and J^T e over the planes."""
    H = np.zeros((4, 4))
    g = np.zeros(4)
    for i in range(J.shape[0]):
        for r in range(2):
            for a in range(4):
                g[a] += J[i, r, a] * e[i, r] * omega[i]
                for b in range(4):
                    H[a, b] += J[i, r, a] * J[i, r, b] * omega[i]
    return H, g


@njit(cache=True, nogil=True)
def refine_axis(
    N: np.ndarray,
    dd: np.ndarray,
    C: np.ndarray,
    w: np.ndarray,
    radius: float,
    sigma: float,
    ref: np.ndarray,
    p0: np.ndarray,
    u0: np.ndarray,
    huber: bool,
    huber_k: float,
    max_iter: int,
    S: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(point, unit direction, robust weights, e, H) after at most `max_iter` Gauss-Newton steps.

    e (k, 2) are the whitened residuals and H (4, 4) the normal matrix at the returned axis
    (with the returned weights): what `fit_axis` needs for chi^2 and the covariance.

    Raises np.linalg.LinAlgError as numpy's Cholesky and solve would: a plane whose residual
    covariance is not positive definite (its pivot on the axis' cylinder), a singular step.

    Args:
        N: (k, 3) unit normals of the planes.
        dd: (k,) their offsets.
        C: (k, 3) their pivots (camera centres).
        w: (k,) their weights.
        radius: the pipe radius [m].
        sigma: a weight-1 normal's standard deviation [rad].
        ref: (3,) the point the axis point is kept closest to.
        p0: (3,) the start point.
        u0: (3,) the start direction (unit).
        huber: Huber weights (IRLS) or none.
        huber_k: the Huber threshold on each plane's whitened residual norm.
        max_iter: the most iterations.
        S: (k, 3, 3) each normal's covariance shape, scaled by sigma^2 / w (isotropic:
            I - n n^T; a limb's own fit: `plane_noise.plane_normal_cov` / sigma^2).
    """
    k = N.shape[0]
    p, u = p0.copy(), u0.copy()
    omega = np.ones(k)
    b1, b2 = basis(u)
    e = np.empty((k, 2))
    J = np.empty((k, 2, 4))
    for _ in range(max_iter):
        _whiten(N, dd, C, w, radius, sigma, p, u, b1, b2, e, J, S)
        if huber:
            for i in range(k):
                m = np.sqrt(e[i, 0] * e[i, 0] + e[i, 1] * e[i, 1])
                omega[i] = 1.0 if m <= huber_k else huber_k / max(m, 1e-300)
        H, g = _normal_equations(J, e, omega)
        step = -np.linalg.solve(H, g)
        for j in range(3):
            u[j] += b1[j] * step[2] + b2[j] * step[3]
        u /= np.sqrt(u[0] * u[0] + u[1] * u[1] + u[2] * u[2])
        for j in range(3):
            p[j] += b1[j] * step[0] + b2[j] * step[1]
        t = (ref[0] - p[0]) * u[0] + (ref[1] - p[1]) * u[1] + (ref[2] - p[2]) * u[2]
        for j in range(3):
            p[j] += t * u[j]
        b1, b2 = basis(u)
        if np.sqrt(step @ step) < 1e-13:
            break
    _whiten(N, dd, C, w, radius, sigma, p, u, b1, b2, e, J, S)
    H, _g = _normal_equations(J, e, omega)
    return p, u, omega, e, H


@njit(cache=True, nogil=True)
def fitted_axis(
    N: np.ndarray, dd: np.ndarray, C: np.ndarray, w: np.ndarray, radius: float, sigma: float,
    ref: np.ndarray, huber: bool, huber_k: float, max_iter: int, S: np.ndarray,
    min_spread: float,
) -> tuple[bool, np.ndarray, np.ndarray, np.ndarray, float, np.ndarray, np.ndarray,
           np.ndarray, np.ndarray]:  # fmt: skip
    """`fit_axis`'s arithmetic: (ok, p, u, omega, chi2, cov, d, off, tilt).

    The start: u the eigenvector of the least eigenvalue of sum w n n^T, p the weighted least
    squares (np.linalg.lstsq, numpy's rcond) of n . p + d = r orthogonal to it; ok False (the
    rest zeros) when the normals' spread sqrt(lambda_1 / trace) is below `min_spread`. Then
    `refine_axis` from it: p, u, omega its point, direction and robust weights; chi2 =
    sum omega e^2; cov (6, 6) `axis_basis.axis_covariance` of H^-1 (np.linalg.solve(H, I),
    as numpy's inv) for d, u with the sign of `axis_basis.canonical_direction`, symmetrised;
    the residuals off (k,) = N p + dd - radius [m] and tilt (k,) = N d [rad]. The numpy
    functions' operations in their order (matrix products as products, LAPACK's eigh,
    lstsq and solve), so their numbers (tests/test_compiled_axis.py). Raises
    np.linalg.LinAlgError as `refine_axis` does, and for a singular H as np.linalg.inv.
    """
    k = N.shape[0]
    lam, V = np.linalg.eigh((N * w.reshape(-1, 1)).T @ N)
    if np.sqrt(max(lam[1], 0.0) / lam.sum()) < min_spread:
        z = np.zeros(3)
        return False, z, z, np.zeros(k), 0.0, np.zeros((6, 6)), z, np.zeros(k), np.zeros(k)
    u0 = np.ascontiguousarray(V[:, 0])
    B = np.empty((3, 2))
    B[:, 0], B[:, 1] = basis(u0)
    sw = np.sqrt(w)
    A = (N @ B) * sw.reshape(-1, 1)
    y = np.linalg.lstsq(A, (radius - dd - N @ ref) * sw, rcond=_EPS * max(k, 2))[0]
    p0 = ref + B @ y
    p, u, omega, e, H = refine_axis(
        N, dd, C, w, radius, sigma, ref, p0, u0, huber, huber_k, max_iter, S
    )
    cov_theta = np.linalg.solve(H, np.eye(4))
    chi2 = 0.0
    for i in range(e.shape[0]):
        for j in range(2):
            chi2 += e[i, j] * e[i, j] * omega[i]
    B[:, 0], B[:, 1] = basis(u)
    J = np.zeros((6, 4))  # axis_covariance's J_out
    J[:3, :2] = B
    slide = (ref - p) @ B
    for i in range(3):
        for j in range(2):
            J[i, 2 + j] = u[i] * slide[j]
    J[3:, 2:] = B
    cov = J @ cov_theta @ J.T
    d = u.copy()
    if u[np.argmax(np.abs(u))] < 0:
        d = -u
        cov[3:, :3] *= -1
        cov[:3, 3:] *= -1
    return True, p, u, omega, chi2, 0.5 * (cov + cov.T), d, N @ p + dd - radius, N @ d
