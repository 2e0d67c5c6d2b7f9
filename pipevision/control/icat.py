"""iCAT task-priority inverse kinematics: regularized pseudo-inverse, TPIK, bell activations.

The math of DESIGN.md section 4 (Simetti & Casalino, JIRS 2016), for a system of ``n`` velocities:

    M         = X^T A X + eta (I - Q)^T (I - Q)
    M^reg     = V diag(s_i / (s_i^2 + p(s_i))) U^T          (M = U S V^T)
    p(s)      = lam (1 + cos(pi s / threshold)) / 2 for 0 <= s <= threshold, else 0
    X^{#,A,Q} = M^reg X^T A A

    W_k   = J_k Q_{k-1} (J_k Q_{k-1})^{#,A_k,Q_{k-1}}
    Q_k   = Q_{k-1} (I - (J_k Q_{k-1})^{#,A_k,I} J_k Q_{k-1})
    rho_k = rho_{k-1} + Sat(Q_{k-1} (J_k Q_{k-1})^{#,A_k,I} W_k (xdot_k - J_k rho_{k-1}))

`icat_pinv` writes the operator literally; `tpik` computes the same recursion, exactly up to
rounding, at the size of each level instead of n x n:
- M is symmetric positive semi-definite, so its SVD is an eigendecomposition, and with Q = I,
  M = B^T B for B = A^(1/2) X: X^{#,A,I} = B^T r(B B^T) A^(3/2) (r(s) = s / (s^2 + p(s)))
  needs only the (m, m) matrix B B^T;
- where no eigenvalue of a matrix lies below the threshold (a Cholesky factorization of M - delta I
  tells), M^reg = M^-1, and two Cholesky factorizations replace the eigendecomposition;
- a DOF whose row and column of Q are exactly zero (an imposed, non-actuated vehicle velocity) can
  no longer move; the levels below work on the free DOFs only.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence

import numpy as np
from scipy.linalg import lapack

Level = tuple[np.ndarray, np.ndarray, np.ndarray]  # (J (m, n), A (m,) or (m, m), xdot (m,))


def raised_cosine(s: np.ndarray, lam: float = 1e-4, threshold: float = 0.01) -> np.ndarray:
    """Singular-value regularization p(s): lam at s = 0, a raised cosine down to 0 at threshold.

    p(s) = lam (1 + cos(pi s / threshold)) / 2 for 0 <= s <= threshold, else 0.
    """
    s = np.asarray(s, dtype=float)
    return np.where(s >= 0.0, _raised_cosine_nonneg(s, lam, threshold), 0.0)


def _raised_cosine_nonneg(s: np.ndarray, lam: float, threshold: float) -> np.ndarray:
    """p(s) for s >= 0; cos(pi) = -1 exactly, so clipping s at the threshold gives 0 beyond it."""
    return 0.5 * lam * (1.0 + np.cos(np.minimum(s, threshold) * (np.pi / threshold)))


def regularized_reciprocal(s: np.ndarray, lam: float = 1e-4, threshold: float = 0.01) -> np.ndarray:
    """Regularized reciprocal s / (s^2 + p(|s|)) of singular (or eigen-) values.

    Odd in s, so an eigenvalue that rounding made slightly negative counts as the SVD counts it.
    """
    s = np.asarray(s, dtype=float)
    mag = np.abs(s)
    if mag.size and mag.min() >= threshold:
        return 1.0 / s  # p vanishes from the threshold on
    return s / (s * s + _raised_cosine_nonneg(mag, lam, threshold))


def regularized_inverse(M: np.ndarray, lam: float = 1e-4, threshold: float = 0.01) -> np.ndarray:
    """M^reg = V diag(s_i / (s_i^2 + p(s_i))) U^T of a square matrix M = U S V^T."""
    U, s, Vt = np.linalg.svd(np.asarray(M, dtype=float))
    return (Vt.T * regularized_reciprocal(s, lam, threshold)) @ U.T


def activation_vector(A: np.ndarray, m: int) -> np.ndarray:
    """Return the (m,) activations of A, given as a vector or as an (m, m) diagonal matrix.

    Raises:
        ValueError: if A has the wrong size, is a non-diagonal matrix or holds negative values.
    """
    A = np.asarray(A, dtype=float)
    if A.ndim == 2:
        if A.shape != (m, m) or np.count_nonzero(A - np.diag(np.diagonal(A))):
            raise ValueError(
                f"activation matrix must be a diagonal ({m}, {m}) matrix, got shape {A.shape}"
                + (" with off-diagonal entries" if A.shape == (m, m) else "")
                + "; pass the vector of activations instead"
            )
        A = np.diagonal(A)
    elif A.shape != (m,):
        raise ValueError(f"activation vector must have shape ({m},), got {A.shape}")
    if m and A.min() < 0.0:
        raise ValueError(f"activations must be >= 0 (they lie in [0, 1]), got min {A.min():g}")
    return A


def icat_pinv(
    X: np.ndarray,
    A: np.ndarray,
    Q: np.ndarray,
    *,
    lam: float = 1e-4,
    threshold: float = 0.01,
    eta: float = 10.0,
) -> np.ndarray:
    """Regularized pseudo-inverse X^{#,A,Q} = M^reg X^T A A, M = X^T A X + eta (I - Q)^T (I - Q).

    Args:
        X: (m, n) matrix, typically a projected task Jacobian J Q.
        A: (m,) activations or their (m, m) diagonal matrix.
        Q: (n, n) projector of the higher-priority levels (I for none).
        lam: maximum regularization lambda added to a vanishing singular value of M.
        threshold: singular values of M below this are regularized (delta).
        eta: weight of the (I - Q) term that keeps the inverse away from higher-priority space.

    Returns:
        (n, m) matrix X^{#,A,Q}.
    """
    X = np.asarray(X, dtype=float)
    if X.ndim != 2:
        raise ValueError(f"X must be an (m, n) matrix, got shape {X.shape}")
    m, n = X.shape
    a = activation_vector(A, m)
    Q = np.asarray(Q, dtype=float)
    if Q.shape != (n, n):
        raise ValueError(f"Q must be ({n}, {n}) for X of shape {X.shape}, got {Q.shape}")
    C = np.eye(n) - Q
    M = X.T @ (a[:, None] * X) + eta * (C.T @ C)
    return regularized_inverse(M, lam, threshold) @ (X.T * (a * a))


def saturate(delta: np.ndarray, rho: np.ndarray, limits: np.ndarray) -> np.ndarray:
    """Sat: scale `delta` uniformly so that no |rho + delta|_i exceeds what remains of limits_i.

    A component already at (or beyond) its limit and pushed further freezes the whole increment.

    Args:
        delta: (n,) increment of the velocity vector.
        rho: (n,) velocity vector so far.
        limits: (n,) positive velocity limits (np.inf for none), same units as rho.

    Returns:
        (n,) alpha * delta with alpha in [0, 1] the largest admissible scale.
    """
    mag = np.abs(delta)
    room = limits - np.sign(delta) * rho  # what remains of each limit in delta's direction
    if (mag <= room).all():
        return delta  # the common case: nothing to scale (also where delta_i = 0, room >= 0)
    moving = mag > 0.0
    alpha = float((np.maximum(room[moving], 0.0) / mag[moving]).min())
    return min(alpha, 1.0) * delta


def tpik(
    levels: Sequence[Level],
    n: int,
    *,
    lam: float = 1e-4,
    threshold: float = 0.01,
    eta: float = 10.0,
    limits: np.ndarray | None = None,
) -> np.ndarray:
    """Solve the iCAT task-priority inverse kinematics and return the velocity vector rho (n,).

    Args:
        levels: (J, A, xdot) per priority level, highest first: J (m, n) task Jacobian, A the (m,)
            activations (or their diagonal matrix), xdot (m,) reference rate. The caller appends
            the final damping level (I, I, 0). Levels whose activations are all zero contribute
            nothing (exactly) and are skipped.
        n: size of the velocity vector.
        lam: maximum singular-value regularization.
        threshold: singular values below this are regularized.
        eta: weight of the higher-priority term in the W pseudo-inverse.
        limits: (n,) positive velocity limits for Sat, np.inf where none; None: no saturation.

    Returns:
        (n,) velocity vector in the order of the Jacobians' columns.
    """
    if limits is not None:
        limits = np.asarray(limits, dtype=float)
        if limits.shape != (n,) or np.any(limits < 0.0):
            raise ValueError(f"limits must be ({n},) and >= 0 (np.inf for none), got {limits}")
    Q = np.eye(n)  # Q_{k-1}, restricted to the DOFs still free (sel)
    q_eye = True  # Q_{k-1} = I exactly
    sel: np.ndarray | None = None  # indices of the free DOFs; None: all n
    pending: tuple[np.ndarray, np.ndarray] | None = None  # (Q_{k-1} T'_k, B_k) not yet in Q
    rho = np.zeros(n)
    for k, (J, A, xdot) in enumerate(levels):
        J = np.asarray(J, dtype=float)
        xdot = np.asarray(xdot, dtype=float)
        if J.ndim != 2 or J.shape[1] != n or xdot.shape != (J.shape[0],):
            raise ValueError(
                f"level {k}: expected J (m, {n}) and xdot (m,), got J {J.shape}, xdot {xdot.shape}"
            )
        m = J.shape[0]
        a = activation_vector(A, m)
        if m == 0 or not a.any():
            continue  # A = 0 gives T = 0 and W = 0: the level changes neither Q nor rho
        if pending is not None:
            Q = Q - pending[0].dot(pending[1])  # Q_{k-1} (I - T X), T X = T' B
            q_eye, pending = False, None
            if not Q.all():
                Q, sel, q_eye = _drop_frozen(Q, sel)
                if sel is not None and sel.size == 0:
                    break  # Q = 0: nothing below can move any DOF
        Js = J if sel is None else J[:, sel]
        sa = np.sqrt(a)
        B = (Js if q_eye else Js.dot(Q)) * sa[:, None]  # A^(1/2) X with X = J Q_{k-1}
        if not B.any():
            continue  # X = 0 (the level needs only frozen DOFs): T = 0 and W = 0 again
        # T = X^{#,A,I} = M^reg X^T A A, M = B^T B: T = M^reg B^T A^(3/2) = T' A^(1/2), and
        # M^reg B^T = B^T r(G) with G = B B^T: decompose the smaller of G (m, m) and M (f, f)
        f = B.shape[1]
        if m == 1:
            g = float(B[0].dot(B[0]))
            Z = B.T * (g / (g * g + _p_scalar(g, lam, threshold)))
        elif m <= f:
            Z = _reg_apply(B.dot(B.T), B, lam, threshold).T  # B^T r(G)
        else:
            Z = _reg_apply(B.T.dot(B), B.T, lam, threshold)
        # Z = M^reg B^T (f, m), T' = Z A, and W with Wb = B M'^reg B^T, where M' = M if
        # Q_{k-1} = I and M' = B^T B + eta (I - Q)^T (I - Q) otherwise
        if q_eye:
            T1 = Z * a
            Wb = B.dot(Z)
        else:
            C = _eye(f) - Q
            M = B.T.dot(B) + eta * C.T.dot(C)
            Wb = B.dot(_reg_apply(M, B.T, lam, threshold))
            T1 = Q.dot(Z * a)
        # Q T W (xdot - J rho) = (Q T') Wb A^(3/2) (xdot - J rho): where a_i = 0, row i of
        # W = A^(-1/2) Wb A^(3/2) is not known from B, but column i of Q T is zero
        step = T1.dot(Wb.dot(a * sa * (xdot - J.dot(rho))))
        if sel is None:
            delta = step
        else:
            delta = np.zeros(n)
            delta[sel] = step
        if limits is not None:
            delta = saturate(delta, rho, limits)
        rho = rho + delta
        pending = (T1, B)
    return rho


def _reg_apply(M: np.ndarray, R: np.ndarray, lam: float, threshold: float) -> np.ndarray:
    """M^reg R for a symmetric positive semi-definite M (f, f) and R (f, c).

    If M - threshold I is positive definite (a Cholesky factorization says so), no eigenvalue
    is regularized and M^reg = M^-1: two Cholesky factorizations cost less than one
    eigendecomposition. Otherwise M = V diag(w) V^T and M^reg = V diag(r(w)) V^T.
    """
    _, info = lapack.dpotrf(M - threshold * _eye(M.shape[0]))
    if info == 0:
        L, _ = lapack.dpotrf(M)
        return lapack.dpotrs(L, R)[0]
    w, V, _ = lapack.dsyevd(M)
    return (V * regularized_reciprocal(w, lam, threshold)).dot(V.T.dot(R))


def _drop_frozen(
    Q: np.ndarray, sel: np.ndarray | None
) -> tuple[np.ndarray, np.ndarray | None, bool]:
    """Restrict Q to the DOFs whose row or column is not exactly zero; say if that is I.

    A DOF with a zero row and column in Q_k is frozen: no lower level can move it, its column of
    every later X is zero and its block of M is eta alone, so dropping it changes no result.
    """
    live = Q.any(axis=0)
    if live.all():
        return Q, sel, False
    live |= Q.any(axis=1)
    idx = np.flatnonzero(live)
    Q = Q[np.ix_(idx, idx)]
    sel = idx if sel is None else sel[idx]
    return Q, sel, bool(np.array_equal(Q, _eye(len(idx))))


@functools.lru_cache(maxsize=64)
def _eye(k: int) -> np.ndarray:
    """A shared, read-only (k, k) identity."""
    eye = np.eye(k)
    eye.setflags(write=False)
    return eye


def _p_scalar(s: float, lam: float, threshold: float) -> float:
    """Scalar raised-cosine regularization p(|s|)."""
    s = abs(s)
    return 0.5 * lam * (1.0 + math.cos(math.pi * s / threshold)) if s <= threshold else 0.0


def increasing_bell(
    x: np.ndarray | float, xmin: np.ndarray | float, xmax: np.ndarray | float
) -> np.ndarray:
    """Smooth step from 0 (x <= xmin) to 1 (x >= xmax): (1 - cos(pi s)) / 2, s clipped to [0, 1].

    s = (x - xmin) / (xmax - xmin); bounds may be arrays, broadcast against x.
    """
    xmin = np.asarray(xmin, dtype=float)
    span = np.asarray(xmax, dtype=float) - xmin
    if not np.all(span > 0.0):
        raise ValueError(f"bell needs xmin < xmax, got xmin={xmin}, xmax={xmax}")
    s = np.clip((np.asarray(x, dtype=float) - xmin) / span, 0.0, 1.0)
    return 0.5 * (1.0 - np.cos(np.pi * s))


def decreasing_bell(
    x: np.ndarray | float, xmin: np.ndarray | float, xmax: np.ndarray | float
) -> np.ndarray:
    """Smooth step from 1 (x <= xmin) to 0 (x >= xmax), the mirror of `increasing_bell`."""
    return 1.0 - increasing_bell(x, xmin, xmax)
