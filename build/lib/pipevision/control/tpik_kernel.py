"""Compiled (numba) kernel of the iCAT TPIK recursion over stacked levels.

`solve_stacked` runs the recursion of DESIGN.md section 4 in one compiled call: the levels' task
Jacobians are stacked once into one (M, n) matrix with row offsets per level, so the hot path has
no Python loop per level or task and no numpy call overhead per operation. Each level works at its
actual size:
- rows whose activation is exactly 0 are left out (their row of A^(1/2) X is zero: they add
  nothing to M, their column of X^{#,A,I} is zero, so they change neither rho nor Q);
- with B = A^(1/2) X and Q_{k-1} = I, M = B^T B, and M^reg B^T = B^T r(B B^T): the smaller of
  B B^T (m, m) and B^T B (f, f) is decomposed, and the factor Z = M^reg B^T serves both
  pseudo-inverses of the level (W = X X^{#,A,I} then, since the eta term vanishes);
- where no eigenvalue of a symmetric positive semi-definite M lies below the threshold (a
  Cholesky factorization of M - threshold I tells), M^reg = M^-1 and a Cholesky solve replaces the
  eigendecomposition (M = V diag(w) V^T, its SVD);
- a DOF whose row and column of Q are exactly zero can no longer move: the levels below work on
  the free DOFs only.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from pipevision.control.symmetric_eig import symmetric_eig


@numba.njit(cache=True)
def _reciprocal(s: float, lam: float, threshold: float) -> float:
    """Regularized reciprocal s / (s^2 + p(|s|)), p the raised cosine (1/s from the threshold)."""
    mag = abs(s)
    if mag >= threshold:
        return 1.0 / s
    return s / (s * s + 0.5 * lam * (1.0 + math.cos(mag * (math.pi / threshold))))


@numba.njit(cache=True)
def _matmul(X: np.ndarray, Y: np.ndarray) -> np.ndarray:
    """X @ Y for small matrices of any strides (transposed views included)."""
    r, c, inner = X.shape[0], Y.shape[1], X.shape[1]
    out = np.zeros((r, c))
    for i in range(r):
        for k in range(inner):
            x = X[i, k]
            for j in range(c):
                out[i, j] += x * Y[k, j]
    return out


@numba.njit(cache=True)
def _gram(B: np.ndarray, Bt: np.ndarray, Q: np.ndarray, eta: float, rows: bool) -> np.ndarray:
    """B B^T (rows) or B^T B + eta (I - Q)^T (I - Q) (eta term only if eta != 0), symmetric.

    Bt is B^T, contiguous (its rows are the columns of B).
    """
    if rows:
        r, inner = B.shape
    else:
        inner, r = B.shape
    out = np.empty((r, r))
    if rows:
        for i in range(r):
            for j in range(i + 1):
                t = 0.0
                for k in range(inner):
                    t += B[i, k] * B[j, k]
                out[i, j] = t
                out[j, i] = t
        return out
    Dt = np.empty((r, r) if eta != 0.0 else (0, 0))  # (I - Q)^T, row i: column i of I - Q
    if eta != 0.0:
        for i in range(r):
            for k in range(r):
                Dt[i, k] = (k == i) - Q[k, i]
    for i in range(r):
        for j in range(i + 1):
            t = 0.0
            for k in range(inner):
                t += Bt[i, k] * Bt[j, k]
            if eta != 0.0:
                c = 0.0
                for k in range(r):
                    c += Dt[i, k] * Dt[j, k]
                t += eta * c
            out[i, j] = t
            out[j, i] = t
    return out


@numba.njit(cache=True)
def _cholesky(M: np.ndarray, shift: float, L: np.ndarray) -> bool:
    """Lower Cholesky factor of M - shift I into L; False where it is not positive definite."""
    f = M.shape[0]
    for j in range(f):
        d = M[j, j] - shift
        for k in range(j):
            d -= L[j, k] * L[j, k]
        if not d > 0.0:
            return False
        d = math.sqrt(d)
        L[j, j] = d
        for i in range(j + 1, f):
            t = M[i, j]
            for k in range(j):
                t -= L[i, k] * L[j, k]
            L[i, j] = t / d
    return True


@numba.njit(cache=True)
def _reg_apply(M: np.ndarray, R: np.ndarray, lam: float, threshold: float) -> np.ndarray:
    """M^reg R for a symmetric positive semi-definite M (f, f) and R (f, c)."""
    f, c = R.shape
    L = np.zeros((f, f))
    if _cholesky(M, threshold, L):  # no eigenvalue below the threshold: M^reg = M^-1
        _cholesky(M, 0.0, L)
        Y = np.empty((f, c))
        for j in range(c):
            for i in range(f):  # L y = r
                t = R[i, j]
                for k in range(i):
                    t -= L[i, k] * Y[k, j]
                Y[i, j] = t / L[i, i]
            for i in range(f - 1, -1, -1):  # L^T x = y
                t = Y[i, j]
                for k in range(i + 1, f):
                    t -= L[k, i] * Y[k, j]
                Y[i, j] = t / L[i, i]
        return Y
    w, V = symmetric_eig(M)
    VtR = _matmul(V.T, R)
    for i in range(f):
        ri = _reciprocal(w[i], lam, threshold)
        for j in range(c):
            VtR[i, j] *= ri
    return _matmul(V, VtR)


@numba.njit(cache=True)
def _saturate(delta: np.ndarray, rho: np.ndarray, limits: np.ndarray) -> np.ndarray:
    """Sat of `pipevision.control.icat.saturate`, in place on delta."""
    alpha = 1.0
    for i in range(delta.size):
        mag = abs(delta[i])
        room = limits[i] - np.sign(delta[i]) * rho[i]
        if mag > room:
            alpha = min(alpha, max(room, 0.0) / mag)
    if alpha < 1.0:
        delta *= alpha
    return delta


@numba.njit(cache=True)
def _any_zero(X: np.ndarray) -> bool:
    """Some entry of X is exactly 0 (np.any(X == 0.0) without the temporary)."""
    for i in range(X.shape[0]):
        for j in range(X.shape[1]):
            if X[i, j] == 0.0:
                return True
    return False


@numba.njit(cache=True)
def _any_nonzero(X: np.ndarray) -> bool:
    """Some entry of X is not 0 (np.any(X != 0.0) without the temporary)."""
    for i in range(X.shape[0]):
        for j in range(X.shape[1]):
            if X[i, j] != 0.0:
                return True
    return False


@numba.njit(cache=True)
def _drop_frozen(Q: np.ndarray, sel: np.ndarray) -> tuple[np.ndarray, np.ndarray, bool]:
    """Restrict Q to the DOFs whose row or column is not exactly zero; say if that is I."""
    f = Q.shape[0]
    live = np.zeros(f, dtype=np.bool_)
    for i in range(f):
        for j in range(f):
            if Q[i, j] != 0.0:
                live[i] = True
                live[j] = True
    idx = np.flatnonzero(live)
    g = idx.size
    Qr = np.empty((g, g))
    is_eye = True
    for i in range(g):
        for j in range(g):
            v = Q[idx[i], idx[j]]
            Qr[i, j] = v
            if v != (1.0 if i == j else 0.0):
                is_eye = False
    return Qr, sel[idx], is_eye


@numba.njit(cache=True)
def solve_stacked(
    J: np.ndarray,
    a: np.ndarray,
    xdot: np.ndarray,
    offsets: np.ndarray,
    limits: np.ndarray,
    saturate: bool,
    lam: float,
    threshold: float,
    eta: float,
    free: np.ndarray,
) -> np.ndarray:
    """TPIK over stacked levels; return rho (n,).

    Args:
        J: (M, n) the levels' Jacobians stacked, highest priority first.
        a: (M,) their activations (>= 0).
        xdot: (M,) their reference rates.
        offsets: (L + 1,) int64, level k holds rows offsets[k]:offsets[k + 1].
        limits: (n,) Sat limits (np.inf for none), used if `saturate`.
        saturate: apply Sat to each level's increment.
        lam: maximum singular-value regularization.
        threshold: singular values below this are regularized.
        eta: weight of the higher-priority term in the W pseudo-inverse.
        free: (L,) int64 output: the number of free DOFs each level worked on (-1: skipped).

    Returns:
        (n,) rho, or an empty array if an activation or a used limit is negative or NaN.
    """
    n = J.shape[1]
    for i in range(a.size):
        if not a[i] >= 0.0:
            return np.zeros(0)  # the caller reports the negative (or NaN) activation
    if saturate:
        for i in range(n):
            if not limits[i] >= 0.0:
                return np.zeros(0)  # and the negative (or NaN) limit
    rho = np.zeros(n)
    Q = np.eye(n)  # Q_{k-1} restricted to the free DOFs sel
    q_eye = True
    sel = np.arange(n)
    T1p = np.zeros((n, 0))  # Q_{k-1} T'_k and B_k of the last level, not yet in Q
    Bp = np.zeros((0, n))
    pending = False
    free[:] = -1
    for k in range(offsets.size - 1):
        rows = np.flatnonzero(a[offsets[k] : offsets[k + 1]] > 0.0) + offsets[k]
        m = rows.size
        if m == 0:
            continue  # A = 0 gives T = 0 and W = 0: the level changes neither Q nor rho
        if pending:
            Q = Q - _matmul(T1p, Bp)
            q_eye, pending = False, False
            if _any_zero(Q):
                Q, sel, q_eye = _drop_frozen(Q, sel)
                if sel.size == 0:
                    break  # Q = 0: nothing below can move any DOF
        f = sel.size
        free[k] = f
        sa = np.sqrt(a[rows])
        Js = np.empty((m, f))
        for i in range(m):
            for j in range(f):
                Js[i, j] = J[rows[i], sel[j]] * sa[i]
        B = Js if q_eye else _matmul(Js, Q)  # A^(1/2) X, X = J Q_{k-1}
        if not _any_nonzero(B):
            continue  # the level needs only frozen DOFs: T = 0 and W = 0 again
        # Z = M^reg B^T with M = B^T B, from the smaller of B B^T (m, m) and B^T B (f, f)
        Bt = np.ascontiguousarray(B.T)
        if m <= f:
            Z = np.ascontiguousarray(_reg_apply(_gram(B, Bt, Q, 0.0, True), B, lam, threshold).T)
        else:
            Z = _reg_apply(_gram(B, Bt, Q, 0.0, False), Bt, lam, threshold)
        Za = np.empty((Z.shape[0], m))  # T' = Z A: T = T' A^(1/2)
        for i in range(Z.shape[0]):
            for j in range(m):
                Za[i, j] = Z[i, j] * a[rows[j]]
        if q_eye:  # M' = M: W's factor Wb = B M^reg B^T
            T1 = Za
            Wb = _matmul(B, Z)
        else:  # M' = B^T B + eta (I - Q)^T (I - Q)
            Mp = _gram(B, Bt, Q, eta, False)
            Wb = _matmul(B, _reg_apply(Mp, Bt, lam, threshold))
            T1 = _matmul(Q, Za)
        # Q T W (xdot - J rho) = (Q T') Wb A^(3/2) (xdot - J rho)
        e = np.empty(m)
        for i in range(m):
            r = rows[i]
            e[i] = (xdot[r] - np.dot(J[r], rho)) * a[r] * sa[i]
        step = _matmul(T1, _matmul(Wb, e.reshape(m, 1)))
        delta = np.zeros(n)
        for j in range(f):
            delta[sel[j]] = step[j, 0]
        if saturate:
            delta = _saturate(delta, rho, limits)
        rho = rho + delta
        T1p, Bp = T1, B
        pending = True
    return rho
