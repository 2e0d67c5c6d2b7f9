"""Eigendecomposition of small symmetric matrices, compiled (numba).

The symmetric positive semi-definite matrices of the TPIK (at most n x n, n = 13 for the UVMS) are
decomposed here rather than through numba's LAPACK binding, whose per-call overhead (workspace
queries, Fortran-order copies) costs more than the arithmetic at these sizes.
"""

from __future__ import annotations

import math

import numba
import numpy as np


@numba.njit(cache=True)
def symmetric_eig(M: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Eigenvalues d (f,) and eigenvectors V (f, f) of a symmetric M = V diag(d) V^T.

    Householder tridiagonalization and the implicit QL algorithm (EISPACK tred2/tql2, as in
    JAMA): for the small matrices here it costs a fraction of a LAPACK call through numba.
    """
    f = M.shape[0]
    V = M.copy()
    d = np.empty(f)
    e = np.zeros(f)
    if f == 1:
        d[0] = V[0, 0]
        V[0, 0] = 1.0
        return d, V
    for j in range(f):
        d[j] = V[f - 1, j]
    for i in range(f - 1, 0, -1):  # tred2: Householder reduction to tridiagonal form
        scale = 0.0
        h = 0.0
        for k in range(i):
            scale += abs(d[k])
        if scale == 0.0:
            e[i] = d[i - 1]
            for j in range(i):
                d[j] = V[i - 1, j]
                V[i, j] = 0.0
                V[j, i] = 0.0
        else:
            for k in range(i):
                d[k] /= scale
                h += d[k] * d[k]
            fv = d[i - 1]
            g = math.sqrt(h)
            if fv > 0:
                g = -g
            e[i] = scale * g
            h -= fv * g
            d[i - 1] = fv - g
            for j in range(i):
                e[j] = 0.0
            for j in range(i):
                fv = d[j]
                V[j, i] = fv
                g = e[j] + V[j, j] * fv
                for k in range(j + 1, i):
                    g += V[k, j] * d[k]
                    e[k] += V[k, j] * fv
                e[j] = g
            fv = 0.0
            for j in range(i):
                e[j] /= h
                fv += e[j] * d[j]
            hh = fv / (h + h)
            for j in range(i):
                e[j] -= hh * d[j]
            for j in range(i):
                fv = d[j]
                g = e[j]
                for k in range(j, i):
                    V[k, j] -= fv * e[k] + g * d[k]
                d[j] = V[i - 1, j]
                V[i, j] = 0.0
        d[i] = h
    for i in range(f - 1):  # accumulate the transformations
        V[f - 1, i] = V[i, i]
        V[i, i] = 1.0
        h = d[i + 1]
        if h != 0.0:
            for k in range(i + 1):
                d[k] = V[k, i + 1] / h
            for j in range(i + 1):
                g = 0.0
                for k in range(i + 1):
                    g += V[k, i + 1] * V[k, j]
                for k in range(i + 1):
                    V[k, j] -= g * d[k]
        for k in range(i + 1):
            V[k, i + 1] = 0.0
    for j in range(f):
        d[j] = V[f - 1, j]
        V[f - 1, j] = 0.0
    V[f - 1, f - 1] = 1.0
    e[0] = 0.0
    for i in range(1, f):  # tql2: implicit QL iterations on the tridiagonal matrix
        e[i - 1] = e[i]
    e[f - 1] = 0.0
    fv = 0.0
    tst1 = 0.0
    eps = 2.0**-52
    for l in range(f):  # noqa: E741
        tst1 = max(tst1, abs(d[l]) + abs(e[l]))
        m = l
        while m < f:
            if abs(e[m]) <= eps * tst1:
                break
            m += 1
        if m > l:
            while True:
                g = d[l]
                p = (d[l + 1] - g) / (2.0 * e[l])
                r = math.hypot(p, 1.0)
                if p < 0:
                    r = -r
                d[l] = e[l] / (p + r)
                d[l + 1] = e[l] * (p + r)
                dl1 = d[l + 1]
                h = g - d[l]
                for i in range(l + 2, f):
                    d[i] -= h
                fv += h
                p = d[m]
                c = 1.0
                c2 = c
                c3 = c
                el1 = e[l + 1]
                s = 0.0
                s2 = 0.0
                for i in range(m - 1, l - 1, -1):
                    c3 = c2
                    c2 = c
                    s2 = s
                    g = c * e[i]
                    h = c * p
                    r = math.hypot(p, e[i])
                    e[i + 1] = s * r
                    s = e[i] / r
                    c = p / r
                    p = c * d[i] - s * g
                    d[i + 1] = h + s * (c * g + s * d[i])
                    for k in range(f):
                        h = V[k, i + 1]
                        V[k, i + 1] = s * V[k, i] + c * h
                        V[k, i] = c * V[k, i] - s * h
                p = -s * s2 * c3 * el1 * e[l] / dl1
                e[l] = s * p
                d[l] = c * p
                if not abs(e[l]) > eps * tst1:
                    break
        d[l] = d[l] + fv
        e[l] = 0.0
    return d, V
