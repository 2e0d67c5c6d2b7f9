"""Central finite differences, on vectors or on configuration manifolds (checks of Jacobians)."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np


def numerical_jacobian(
    fun: Callable[[np.ndarray], np.ndarray],
    x0: np.ndarray,
    n: int | None = None,
    *,
    step: float = 1e-6,
    retract: Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None,
    difference: Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None,
) -> np.ndarray:
    """Jacobian d fun / d x at x0 by central differences, (m, n).

    Args:
        fun: maps a point to an (m,) array (or a scalar).
        x0: the point.
        n: tangent dimension; default x0.size (needed when `retract` moves on a manifold whose
            tangent space is smaller than x0, e.g. a configuration holding a quaternion).
        step: difference step, in the tangent coordinates.
        retract: retract(x, dx) -> the point reached from x along the tangent vector dx (n,);
            default x + dx. For the UVMS: ``lambda c, dy: model.integrate(c, dy)``.
        difference: difference(f1, f0) -> (m,) of two outputs; default f1 - f0. Use it for outputs
            on a manifold (rotations: the log of f1 f0^T) or angles (wrapped differences).

    Returns:
        (m, n) array; column i is (fun(x0 + h e_i) - fun(x0 - h e_i)) / (2 h).
    """
    x0 = np.asarray(x0, dtype=float)
    n = x0.size if n is None else n
    move = retract if retract is not None else (lambda x, dx: x + dx.reshape(x.shape))
    diff = difference if difference is not None else (lambda a, b: np.subtract(a, b))
    cols = []
    for i in range(n):
        e = np.zeros(n)
        e[i] = step
        d = diff(np.asarray(fun(move(x0, e))), np.asarray(fun(move(x0, -e))))
        cols.append(np.atleast_1d(np.asarray(d, dtype=float)).ravel() / (2.0 * step))
    return np.stack(cols, axis=1)
