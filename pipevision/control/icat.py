"""iCAT task-priority inverse kinematics: regularized pseudo-inverse, TPIK, bell activations.

The math of DESIGN.md section 4 (Simetti & Casalino, JIRS 2016), for a system of ``n`` velocities:

    M         = X^T A X + eta (I - Q)^T (I - Q)
    M^reg     = V diag(s_i / (s_i^2 + p(s_i))) U^T          (M = U S V^T)
    p(s)      = lam (1 + cos(pi s / threshold)) / 2 for 0 <= s <= threshold, else 0
    X^{#,A,Q} = M^reg X^T A A

    W_k   = J_k Q_{k-1} (J_k Q_{k-1})^{#,A_k,Q_{k-1}}
    Q_k   = Q_{k-1} (I - (J_k Q_{k-1})^{#,A_k,I} J_k Q_{k-1})
    rho_k = rho_{k-1} + Sat(Q_{k-1} (J_k Q_{k-1})^{#,A_k,I} W_k (xdot_k - J_k rho_{k-1}))

`icat_pinv` writes the operator literally and `tpik_literal` the recursion with it, n x n
everywhere, skipping the levels whose activations are all 0 (the plain reference); `tpik`
computes the same recursion, exactly up to rounding, in the compiled kernel of
`pipevision.control.tpik_kernel`, at each level's actual size.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from pipevision.control.tpik_kernel import solve_stacked
from pipevision.errors import ArgumentError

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
        ArgumentError: if A has the wrong size, is a non-diagonal matrix or holds negative values.
    """
    A = np.asarray(A, dtype=float)
    if A.ndim == 2:
        if A.shape != (m, m) or np.count_nonzero(A - np.diag(np.diagonal(A))):
            raise ArgumentError(
                f"activation matrix must be a diagonal ({m}, {m}) matrix, got shape {A.shape}"
                + (" with off-diagonal entries" if A.shape == (m, m) else "")
                + "; pass the vector of activations instead"
            )
        A = np.diagonal(A)
    elif A.shape != (m,):
        raise ArgumentError(f"activation vector must have shape ({m},), got {A.shape}")
    if m and not A.min() >= 0.0:  # NaN too, as `tpik` rejects it
        raise ArgumentError(f"activations must be >= 0 (they lie in [0, 1]), got min {A.min():g}")
    return A


def level_is_inactive(a: np.ndarray) -> bool:
    """The skip rule of `tpik` and `tpik_literal`: no activation of the level is > 0.

    `a` are a level's (m,) activations, already checked >= 0 (`activation_vector`): all exactly 0
    then. The kernel (`tpik_kernel.solve_stacked`) keeps a level's rows with a > 0 and skips the
    level where there are none. With A = 0, X^{#,A,Q} = M^reg X^T A A = 0, so T = 0 and W = 0 and
    the level changes neither rho nor Q.
    """
    return not bool(np.any(a > 0.0))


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
        raise ArgumentError(f"X must be an (m, n) matrix, got shape {X.shape}")
    m, n = X.shape
    a = activation_vector(A, m)
    Q = np.asarray(Q, dtype=float)
    if Q.shape != (n, n):
        raise ArgumentError(f"Q must be ({n}, {n}) for X of shape {X.shape}, got {Q.shape}")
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
    return tpik_with_free_dofs(levels, n, lam=lam, threshold=threshold, eta=eta, limits=limits)[0]


def tpik_with_free_dofs(
    levels: Sequence[Level],
    n: int,
    *,
    lam: float = 1e-4,
    threshold: float = 0.01,
    eta: float = 10.0,
    limits: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """`tpik`, and the (L,) number of free DOFs each level worked on (-1 where skipped)."""
    if limits is None:
        lim, sat = _NO_LIMITS, False
    else:
        lim, sat = _float_array(limits), True
        if lim.shape != (n,):
            raise ArgumentError(f"limits must be ({n},) and >= 0 (np.inf for none), got {limits}")
    J, a, xdot, offsets = stack_levels(levels, n)
    free = np.empty(len(levels), dtype=np.int64)
    rho = solve_stacked(
        J, a, xdot, offsets, lim, sat, float(lam), float(threshold), float(eta), free
    )
    if rho.shape[0] != n:  # the kernel found a negative (or NaN) activation or limit
        if sat and not np.all(lim >= 0.0):
            raise ArgumentError(f"limits must be ({n},) and >= 0 (np.inf for none), got {limits}")
        k = int(np.searchsorted(offsets, int(np.argmin(np.nan_to_num(a, nan=-1.0))), "right")) - 1
        raise ArgumentError(f"level {k}: activations must be >= 0 (they lie in [0, 1]), got {a}")
    return rho, free


_NO_LIMITS = np.zeros(0)
_F64 = np.dtype(np.float64)


def _float_array(x: object) -> np.ndarray:
    """Return x as a float64 array, without a copy (or a numpy call) where it already is one."""
    if type(x) is np.ndarray and x.dtype == _F64:
        return x
    return np.asarray(x, dtype=float)


def stack_levels(
    levels: Sequence[Level], n: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Stack the levels into J (M, n), a (M,), xdot (M,) and row offsets (L + 1,) int64.

    Raises:
        ArgumentError: if a level's J is not (m, n), its xdot not (m,) or its activations neither
            (m,) nor an (m, m) diagonal matrix. (Negative activations: `tpik` reports them.)
    """
    Js, vectors, xdots, offsets = [], [], [], [0]
    nd, f64 = np.ndarray, _F64
    total = 0
    for k, (J, A, xdot) in enumerate(levels):
        # the checks of _float_array inline: this loop is most of a solve's Python side
        if type(J) is not nd or J.dtype != f64:
            J = np.asarray(J, dtype=float)
        if type(A) is not nd or A.dtype != f64:
            A = np.asarray(A, dtype=float)
        if type(xdot) is not nd or xdot.dtype != f64:
            xdot = np.asarray(xdot, dtype=float)
        shape = J.shape
        m = shape[0] if len(shape) == 2 else -1
        if m < 0 or shape[1] != n or xdot.shape != (m,):
            raise ArgumentError(
                f"level {k}: expected J (m, {n}) and xdot (m,), got J {shape}, xdot {xdot.shape}"
            )
        Js.append(J)
        vectors.append(A if A.shape == (m,) else activation_vector(A, m))
        xdots.append(xdot)
        total += m
        offsets.append(total)
    if not Js:
        return np.zeros((0, n)), np.zeros(0), np.zeros(0), np.zeros(1, dtype=np.int64)
    ax = np.concatenate(vectors + xdots)
    return np.concatenate(Js), ax[:total], ax[total:], np.array(offsets, dtype=np.int64)


def tpik_literal(
    levels: Sequence[Level],
    n: int,
    *,
    lam: float = 1e-4,
    threshold: float = 0.01,
    eta: float = 10.0,
    limits: np.ndarray | None = None,
) -> np.ndarray:
    """The TPIK recursion written out with `icat_pinv`, n x n everywhere: the plain reference.

    Same arguments and result as `tpik` (up to rounding); two SVDs of (n, n) matrices per level.
    A level whose activations are all exactly 0 is skipped, by the rule of `tpik`
    (`level_is_inactive`; the lab's C++, GRAAL-Lab tpik, skips a level where Eigen's `A.isZero()`,
    all |a| <= 1e-12, a slightly wider rule): it would change neither rho nor Q.
    """
    kw = {"lam": lam, "threshold": threshold, "eta": eta}
    eye = np.eye(n)
    rho, Q = np.zeros(n), eye
    for J, A, xdot in levels:
        if level_is_inactive(activation_vector(A, np.shape(J)[0])):
            continue  # A = 0: T = 0 and W = 0
        X = J @ Q
        W = X @ icat_pinv(X, A, Q, **kw)
        T = icat_pinv(X, A, eye, **kw)
        delta = Q @ T @ W @ (xdot - J @ rho)
        if limits is not None:
            delta = saturate(delta, rho, limits)
        rho = rho + delta
        Q = Q @ (eye - T @ X)
    return rho


def increasing_bell(
    x: np.ndarray | float, xmin: np.ndarray | float, xmax: np.ndarray | float
) -> np.ndarray:
    """Smooth step from 0 (x <= xmin) to 1 (x >= xmax): (1 - cos(pi s)) / 2, s clipped to [0, 1].

    s = (x - xmin) / (xmax - xmin); bounds may be arrays, broadcast against x.
    """
    xmin = np.asarray(xmin, dtype=float)
    span = np.asarray(xmax, dtype=float) - xmin
    if not np.all(span > 0.0):
        raise ArgumentError(f"bell needs xmin < xmax, got xmin={xmin}, xmax={xmax}")
    s = np.clip((np.asarray(x, dtype=float) - xmin) / span, 0.0, 1.0)
    return 0.5 * (1.0 - np.cos(np.pi * s))


def decreasing_bell(
    x: np.ndarray | float, xmin: np.ndarray | float, xmax: np.ndarray | float
) -> np.ndarray:
    """Smooth step from 1 (x <= xmin) to 0 (x >= xmax), the mirror of `increasing_bell`."""
    return 1.0 - increasing_bell(x, xmin, xmax)
