"""Tests of the iCAT regularized pseudo-inverse, the TPIK recursion and the bell activations."""

from __future__ import annotations

import inspect
import json

import numpy as np
import pytest
from conftest import SHARED, require_shared

from pipevision.control.icat import (
    decreasing_bell,
    icat_pinv,
    increasing_bell,
    level_is_inactive,
    raised_cosine,
    regularized_inverse,
    regularized_reciprocal,
    saturate,
    tpik,
    tpik_literal,
    tpik_with_free_dofs,
)
from pipevision.control.kcl import KclConfig
from pipevision.control.symmetric_eig import symmetric_eig

DEFAULT_ETA = KclConfig().eta  # ours; the lab's C++ has eta 1

GOLDEN = SHARED / "reference" / "icat-golden.json"
# rho of the golden file (the lab's own implementation, MATLAB under Octave), kept here so that
# the test runs in a checkout without ../shared; test_golden_file_unchanged ties the two
GOLDEN_RHO = [
    -0.01152281565068313, -0.0218908043894824, 0.006811169016844264, -0.01294549249369307,
    -0.02061660312530025, 0.01010919297225524, -0.008135457030715526, -0.01385466080576156,
    0.01770244489969969, -0.0005512444762143603, -0.006063939690775781, 0.02448689840276396,
]  # fmt: skip
GOLDEN_INPUTS = {
    "A1": [1, 1, 1, 0.5, 0.2, 0],
    "A2": [0.3, 1, 0],
    "xdot1": [0.1, -0.2, 0.05, 0.3, 0, -0.1],
    "xdot2": [0.2, 0.1, -0.3],
    "lambda": 1e-4,
    "threshold": 0.01,
    "eta": 10,
}


def final_level(n):
    return (np.eye(n), np.ones(n), np.zeros(n))


def random_problem(rng, n, dims, *, act_choices=(0.0, 0.3, 1.0, None)):
    levels = []
    for m in dims:
        J = rng.standard_normal((m, n))
        a = np.array([rng.uniform() if c is None else c for c in rng.choice(act_choices, m)])
        levels.append((J, a, rng.standard_normal(m)))
    return levels + [final_level(n)]


def test_golden_reference_reproduced():
    """Saturation off, the engine reproduces the lab's implementation to 1e-9 (DESIGN.md 4)."""
    inp, n = GOLDEN_INPUTS, 12
    i, j = np.meshgrid(np.arange(6), np.arange(n), indexing="ij")
    J1 = np.sin(1.0 + i + 6 * j)  # column-major fill of sin(1..72)
    i, j = np.meshgrid(np.arange(3), np.arange(n), indexing="ij")
    J2 = np.cos(0.7 * (1.0 + i + 3 * j))  # column-major fill of cos(0.7 (1..36))
    levels = [
        (J1, np.array(inp["A1"], float), np.array(inp["xdot1"], float)),
        (J2, np.array(inp["A2"], float), np.array(inp["xdot2"], float)),
        final_level(n),
    ]
    kw = {"lam": inp["lambda"], "threshold": inp["threshold"], "eta": float(inp["eta"])}
    expected = np.array(GOLDEN_RHO)
    np.testing.assert_allclose(tpik(levels, n, **kw), expected, rtol=0, atol=1e-9)
    np.testing.assert_allclose(tpik_literal(levels, n, **kw), expected, rtol=0, atol=1e-9)


def test_golden_file_unchanged():
    require_shared(GOLDEN)
    golden = json.loads(GOLDEN.read_text())
    assert golden["rho"] == GOLDEN_RHO
    assert golden["n"] == 12
    assert {k: golden["inputs"][k] for k in GOLDEN_INPUTS} == GOLDEN_INPUTS


@pytest.mark.parametrize("seed", range(6))
def test_fast_tpik_equals_literal_recursion(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(4, 14))
    dims = [int(rng.integers(1, n + 1)) for _ in range(int(rng.integers(1, 7)))]
    levels = random_problem(rng, n, dims)
    # near-singular and small rows exercise the regularized (eigendecomposition) branches
    J, a, x = levels[0]
    if J.shape[0] > 1:
        J[1] = J[0] * (1.0 + 1e-4)
    levels[-2] = (0.05 * levels[-2][0], levels[-2][1], levels[-2][2])
    expected = tpik_literal(levels, n)
    np.testing.assert_allclose(tpik(levels, n), expected, rtol=0, atol=1e-11)
    limits = rng.uniform(0.05, 0.5, n)
    np.testing.assert_allclose(
        tpik(levels, n, limits=limits), tpik_literal(levels, n, limits=limits), rtol=0, atol=1e-11
    )


@pytest.mark.parametrize("seed", range(40))
def test_compiled_tpik_matches_literal_on_random_hierarchies(seed):
    """Seeded random hierarchies: rank-deficient levels, activations at and near 0 and 1, Sat."""
    rng = np.random.default_rng(1000 + seed)
    n = int(rng.integers(3, 16))
    levels = []
    for _ in range(int(rng.integers(1, 9))):
        m = int(rng.integers(1, n + 2))
        J = rng.standard_normal((m, n))
        if m > 1 and rng.uniform() < 0.5:  # rank-deficient: rows from a smaller basis
            rank = int(rng.integers(1, m))
            J = rng.standard_normal((m, rank)) @ rng.standard_normal((rank, n))
        if rng.uniform() < 0.3:  # a level that needs only some DOFs
            J[:, rng.uniform(size=n) < 0.4] = 0.0
        kinds = rng.integers(0, 5, m)
        a = np.select(
            [kinds == 0, kinds == 1, kinds == 2, kinds == 3],
            [np.zeros(m), np.ones(m), rng.uniform(0, 1e-3, m), 1.0 - rng.uniform(0, 1e-3, m)],
            rng.uniform(size=m),
        )
        levels.append((J * 10.0 ** rng.uniform(-2, 1), a, rng.standard_normal(m)))
    levels.append(final_level(n))
    limits = rng.uniform(0.05, 1.0, n) if seed % 2 else None
    kw = {"eta": float(rng.choice([0.0, 1.0, 10.0])), "limits": limits}
    np.testing.assert_allclose(
        tpik(levels, n, **kw), tpik_literal(levels, n, **kw), rtol=0, atol=1e-9
    )


def test_negative_activation_or_limit_named():
    levels = [(np.ones((2, 4)), np.ones(2), np.ones(2)), (np.ones((2, 4)), [1.0, -0.5], np.ones(2))]
    with pytest.raises(ValueError, match="level 1: activations must be >= 0"):
        tpik(levels, 4)
    nan = [levels[0], (np.ones((2, 4)), [1.0, np.nan], np.ones(2))]
    with pytest.raises(ValueError, match="level 1: activations must be >= 0"):
        tpik(nan, 4)
    for bad in (levels, nan):  # the reference rejects them as tpik does
        with pytest.raises(ValueError, match="activations must be >= 0"):
            tpik_literal(bad, 4)
    with pytest.raises(ValueError, match="limits must be"):
        tpik(levels[:1], 4, limits=np.array([1.0, -1.0, 1.0, 1.0]))


def test_frozen_dofs_are_dropped_without_changing_the_result():
    rng = np.random.default_rng(7)
    n, k = 13, 6
    J0 = np.hstack([np.zeros((k, n - k)), np.eye(k)])
    for mask in (np.ones(k), np.array([0.0, 0.0, 0.0, 1.0, 1.0, 0.0])):
        v_meas = rng.standard_normal(k)
        J_vehicle_only = np.hstack([np.zeros((2, n - k)), rng.standard_normal((2, k))])
        levels = [(J0, mask, v_meas), (J_vehicle_only, np.ones(2), rng.standard_normal(2))]
        levels += random_problem(rng, n, [2, 3, 3, 7])
        rho, free = tpik_with_free_dofs(levels, n)
        assert free[0] == n and free[1] == n - int(mask.sum())  # the reduction really happened
        np.testing.assert_allclose(rho, tpik_literal(levels, n), rtol=0, atol=1e-11)
        on = mask > 0
        np.testing.assert_allclose(rho[n - k :][on], v_meas[on], rtol=0, atol=1e-12)


def test_icat_pinv_is_moore_penrose_for_full_activation_and_no_projector():
    rng = np.random.default_rng(1)
    X = rng.standard_normal((4, 9))
    np.testing.assert_allclose(icat_pinv(X, np.ones(4), np.eye(9)), np.linalg.pinv(X), atol=1e-12)


def test_icat_pinv_accepts_diagonal_matrix_and_rejects_others():
    rng = np.random.default_rng(2)
    X, Q = rng.standard_normal((3, 5)), rng.standard_normal((5, 5))
    a = np.array([0.2, 1.0, 0.0])
    np.testing.assert_array_equal(icat_pinv(X, a, Q), icat_pinv(X, np.diag(a), Q))
    with pytest.raises(ValueError, match="off-diagonal"):
        icat_pinv(X, np.ones((3, 3)), Q)
    with pytest.raises(ValueError, match=r"shape \(3,\), got \(4,\)"):
        icat_pinv(X, np.ones(4), Q)
    with pytest.raises(ValueError, match=">= 0"):
        icat_pinv(X, -a, Q)
    with pytest.raises(ValueError, match=r"Q must be \(5, 5\)"):
        icat_pinv(X, a, np.eye(4))


def test_regularization_shape():
    lam, thr = 1e-4, 0.01
    s = np.linspace(-0.02, 0.03, 501)
    p = raised_cosine(s, lam, thr)
    assert raised_cosine(0.0, lam, thr) == pytest.approx(lam)
    assert raised_cosine(thr, lam, thr) == 0.0
    assert np.all(p[(s < 0) | (s >= thr)] == 0.0)
    inside = (s >= 0) & (s <= thr)
    assert np.all(np.diff(p[inside]) <= 0)  # decreasing from lam to 0
    big = np.array([thr, 0.5, 3.0, -2.0])
    np.testing.assert_array_equal(regularized_reciprocal(big, lam, thr), 1.0 / big)
    assert regularized_reciprocal(np.array([0.0]), lam, thr)[0] == 0.0
    r = regularized_reciprocal(s, lam, thr)
    np.testing.assert_allclose(r, -regularized_reciprocal(-s, lam, thr))  # odd
    assert np.max(np.abs(np.diff(r))) < 60.0  # bounded by 1/(2 sqrt(lam)) = 50: no blow-up
    rng = np.random.default_rng(3)
    M = rng.standard_normal((5, 5))
    np.testing.assert_allclose(
        regularized_inverse(M @ M.T + np.eye(5)), np.linalg.inv(M @ M.T + np.eye(5))
    )


def test_feasible_top_priority_task_tracked_exactly_whatever_lies_below():
    rng = np.random.default_rng(4)
    n = 13
    for _ in range(10):
        J1 = rng.standard_normal((5, n))
        x1 = rng.standard_normal(5)
        levels = [(J1, np.ones(5), x1)] + random_problem(rng, n, [7, 3, 13, 2])
        np.testing.assert_allclose(J1 @ tpik(levels, n), x1, atol=1e-10)


def test_second_task_tracked_in_the_null_space_of_the_first():
    rng = np.random.default_rng(5)
    n = 10
    J1, J2 = rng.standard_normal((3, n)), rng.standard_normal((4, n))
    x1, x2 = rng.standard_normal(3), rng.standard_normal(4)
    rho = tpik([(J1, np.ones(3), x1), (J2, np.ones(4), x2), final_level(n)], n)
    np.testing.assert_allclose(J1 @ rho, x1, atol=1e-10)
    np.testing.assert_allclose(J2 @ rho, x2, atol=1e-10)
    # and the final level removes every component that neither task needs (minimum norm)
    J = np.vstack([J1, J2])
    np.testing.assert_allclose(rho, np.linalg.pinv(J) @ np.concatenate([x1, x2]), atol=1e-9)


def test_inactive_inequality_task_changes_nothing():
    rng = np.random.default_rng(6)
    n = 13
    levels = random_problem(rng, n, [6, 3, 3], act_choices=(1.0,))
    idle = (rng.standard_normal((7, n)), np.zeros(7), rng.standard_normal(7))
    for at in range(len(levels)):
        with_idle = levels[:at] + [idle] + levels[at:]
        np.testing.assert_array_equal(tpik(with_idle, n), tpik(levels, n))
        np.testing.assert_array_equal(tpik_literal(with_idle, n), tpik_literal(levels, n))
    # why both may skip it: the operator with A = 0 is exactly 0, so T = 0 and W = 0
    X, Q = idle[0], np.diag(rng.uniform(size=n))
    for P in (np.eye(n), Q):
        np.testing.assert_array_equal(icat_pinv(X, idle[1], P), np.zeros((n, 7)))


def test_default_eta_is_the_controllers():
    """The eta `tpik` (and so the bench's 'ours') defaults to is the one KinematicControl uses."""
    for fn in (tpik, tpik_literal, tpik_with_free_dofs, icat_pinv):
        assert inspect.signature(fn).parameters["eta"].default == DEFAULT_ETA


@pytest.mark.parametrize("eta", [1.0, DEFAULT_ETA])  # the lab's (GRAAL-Lab tpik) and ours
@pytest.mark.parametrize("seed", [11, 12, 13, 14])
def test_literal_reference_skips_zero_activation_levels_as_tpik_does(monkeypatch, seed, eta):
    """tpik_literal (the reference of tools/bench_tpik.py) decomposes only the levels with some
    activation > 0 (two SVDs each), skips the very levels `tpik` skips, its result does not depend
    on the Jacobian of a level at A = 0, and it agrees with `tpik`."""
    rng = np.random.default_rng(seed)
    n = 13
    dims = [6, 7, 1, 1, 2, 3, 3, 7]
    levels = random_problem(rng, n, dims, act_choices=(0.0, 0.4, 1.0, None))
    # levels of all-zero activation, some of them between active ones (always level 1)
    off = sorted({1, *(int(k) for k in rng.choice(np.arange(2, len(dims)), 2, replace=False))})
    for k in off:
        J, _, x = levels[k]
        levels[k] = (J, np.zeros(dims[k]), x)
    levels[0] = (levels[0][0], np.ones(dims[0]), levels[0][2])  # some level active for certain
    for k in set(range(1, len(dims))) - set(off):  # the others active, some rows at 0
        J, a, x = levels[k]
        a = a.copy()
        a[int(rng.integers(dims[k]))] = rng.uniform(0.1, 1.0)
        levels[k] = (J, a, x)
    active = [k for k, (_, a, _) in enumerate(levels) if not level_is_inactive(a)]
    assert active == [k for k in range(len(levels)) if k not in off]
    _, free = tpik_with_free_dofs(levels, n, eta=eta)
    assert [k for k in range(len(levels)) if free[k] < 0] == off  # tpik skips the same levels

    calls = []
    inverse = regularized_inverse

    def counting(M, lam=1e-4, threshold=0.01):
        calls.append(M.shape)
        return inverse(M, lam, threshold)

    monkeypatch.setattr("pipevision.control.icat.regularized_inverse", counting)
    limits = rng.uniform(0.05, 0.5, n)
    for lim in (None, limits):
        calls.clear()
        rho = tpik_literal(levels, n, eta=eta, limits=lim)
        assert calls == [(n, n)] * (2 * len(active))  # two decompositions per active level
        np.testing.assert_allclose(tpik(levels, n, eta=eta, limits=lim), rho, rtol=0, atol=1e-12)
        # the skipped levels' Jacobians (arbitrary, NaN-free) and references do not matter
        other = list(levels)
        for k in off:
            other[k] = (
                1e6 * rng.standard_normal((dims[k], n)),
                levels[k][1],
                rng.uniform(size=dims[k]),
            )
        np.testing.assert_array_equal(tpik_literal(other, n, eta=eta, limits=lim), rho)
        np.testing.assert_array_equal(
            tpik_literal([levels[k] for k in active], n, eta=eta, limits=lim), rho
        )


@pytest.mark.parametrize("level", [0, 1, 2])
def test_output_continuous_through_activation_ramp(level):
    rng = np.random.default_rng(8)
    n = 9
    levels = random_problem(rng, n, [3, 4, 2], act_choices=(1.0,))

    def rho_at(a):
        lv = list(levels)
        J, A, x = lv[level]
        lv[level] = (J, np.full(len(A), a), x)
        return tpik(lv, n)

    def max_jump(steps):
        rhos = np.array([rho_at(a) for a in np.linspace(0.0, 1.0, steps + 1)])
        return np.abs(np.diff(rhos, axis=0)).max()

    coarse, fine = max_jump(400), max_jump(1600)
    # a continuous output: jumps shrink with the step (a jump would stay the same size)
    assert fine < 0.5 * coarse
    assert fine < 0.05 * np.abs(rho_at(1.0) - rho_at(0.0)).max() + 1e-12


def test_saturation_scales_uniformly_and_respects_limits():
    rho = np.array([0.5, -0.2, 0.0])
    limits = np.array([1.0, 0.3, np.inf])
    delta = np.array([1.0, -0.05, 5.0])
    out = saturate(delta, rho, limits)
    np.testing.assert_allclose(out, 0.5 * delta)  # joint 0 has 0.5 left of its 1.0 limit
    np.testing.assert_array_equal(saturate(0.1 * delta, rho, limits), 0.1 * delta)
    np.testing.assert_array_equal(saturate(np.zeros(3), rho, limits), np.zeros(3))
    # at the limit and pushed outwards: nothing moves; pulled inwards: free
    at = np.array([1.0, 0.0, 0.0])
    np.testing.assert_array_equal(saturate(np.array([0.1, 0.1, 0.0]), at, limits), np.zeros(3))
    np.testing.assert_array_equal(saturate(np.array([-0.1, 0.1, 0]), at, limits), [-0.1, 0.1, 0])

    rng = np.random.default_rng(9)
    n = 13
    for _ in range(10):
        levels = random_problem(rng, n, [6, 7, 1, 2, 3], act_choices=(1.0, None))
        limits = rng.uniform(0.05, 0.3, n)
        rho = tpik(levels, n, limits=limits)
        assert np.all(np.abs(rho) <= limits * (1 + 1e-12))
    with pytest.raises(ValueError, match="limits must be"):
        tpik(levels, n, limits=np.ones(3))


def test_level_shape_errors():
    with pytest.raises(ValueError, match=r"level 1: expected J \(m, 4\)"):
        tpik(
            [(np.ones((2, 4)), np.ones(2), np.ones(2)), (np.ones((2, 5)), np.ones(2), np.ones(2))],
            4,
        )
    with pytest.raises(ValueError, match="xdot"):
        tpik([(np.ones((2, 4)), np.ones(2), np.ones(3))], 4)


def test_bells():
    x = np.linspace(-1.0, 3.0, 401)
    up = increasing_bell(x, 0.0, 2.0)
    assert np.all(up[x <= 0.0] == 0.0) and np.all(up[x >= 2.0] == 1.0)
    assert increasing_bell(1.0, 0.0, 2.0) == pytest.approx(0.5)
    assert np.all(np.diff(up) >= 0.0)
    np.testing.assert_allclose(decreasing_bell(x, 0.0, 2.0), 1.0 - up)
    np.testing.assert_allclose(up, 1.0 - increasing_bell(2.0 - x, 0.0, 2.0), atol=1e-15)  # symmetry
    # smooth: zero slope at both ends
    h = 1e-6
    assert increasing_bell(h, 0.0, 2.0) < 1e-10 and 1.0 - increasing_bell(2.0 - h, 0.0, 2.0) < 1e-10
    with pytest.raises(ValueError, match="xmin < xmax"):
        increasing_bell(0.0, 1.0, 1.0)


@pytest.mark.parametrize("f", [1, 2, 5, 13])
def test_symmetric_eig_against_numpy(f):
    rng = np.random.default_rng(f)
    X = rng.standard_normal((f, max(1, f - 2)))
    for M in (X @ X.T, X @ X.T + np.eye(f), np.zeros((f, f)), np.diag(rng.uniform(size=f))):
        w, V = symmetric_eig(M)
        np.testing.assert_allclose((V * w) @ V.T, M, atol=1e-12)
        np.testing.assert_allclose(V.T @ V, np.eye(f), atol=1e-12)
        np.testing.assert_allclose(np.sort(w), np.linalg.eigvalsh(M), atol=1e-12)
