"""Benchmark one full iCAT TPIK solve for the 13-DOF UVMS (7 arm joints + 6 vehicle DOFs).

Prints one table, a row per problem set and eta: the median CPU time of one solve of the project's
`tpik` (the compiled kernel of `pipevision.control.tpik_kernel`) and of the plain numpy reference
`tpik_literal` (the literal n x n recursion: `icat_pinv` twice per level, SVDs of 13 x 13 matrices)
on the same problem, their ratio, and their agreement (max |tpik - tpik_literal| over rho; above
1e-9 the bench fails). The reference skips the levels whose activations are all 0 by `tpik`'s own
rule (`icat.level_is_inactive`); the bench prints the levels each skips and fails if the reference
skips one `tpik` decomposes. Two settings of eta, the weight of the higher-priority term:
- eta 1, the lab's setting (GRAAL-Lab tpik's iCAT level adds (I - Q)^T (I - Q) unweighted);
- the project's eta, `KclConfig.eta` (pipevision/control/kcl.py, also the default of `tpik`).
The four (tpik and tpik_literal at either eta) are timed in alternating batches in the same run, so
that every ratio compares things timed side by side; the ratio is the comparison, the absolute
times only an indication of this machine's state. One core: the process is pinned to one CPU and
BLAS to one thread. CPU time (time.process_time) is the steadier measure on a shared machine.
Everything printed is measured in this run; the bench builds and times no C++. Problem sets:
- the generic hierarchy of issue 16: dense random Jacobians of dims 6, 7, 1, 1, 2, 3, 3, 7 plus
  the final level (I, I, 0), activations uniform in [0.2, 1] (nothing to exploit);
- the MARIS grasp action's full hierarchy on the UVMS model (underactuation on top, then joint
  limits, manipulability, occlusion, camera centering, ee position, ee orientation, arm shape,
  final), TPIK 1 and TPIK 2, at a mid-approach configuration with the activations it has there,
  and with every level below the top forced to activation 0.5 (all active, as mid-transition).

Usage: .venv/bin/python tools/bench_tpik.py [--solves 2000]
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"  # before numpy loads its BLAS

import argparse  # noqa: E402
import statistics  # noqa: E402
import time  # noqa: E402
from collections.abc import Callable  # noqa: E402

import numpy as np  # noqa: E402

from pipevision.control.icat import (  # noqa: E402
    activation_vector,
    level_is_inactive,
    tpik,
    tpik_literal,
    tpik_with_free_dofs,
)
from pipevision.control.kcl import KclConfig, KinematicControl  # noqa: E402
from pipevision.control.maris import Q_ARM_STOW, maris_actions  # noqa: E402
from pipevision.control.tasks import TaskContext  # noqa: E402
from pipevision.control.uvms import UvmsModel  # noqa: E402
from pipevision.robot import Q_ARM_GRASP  # noqa: E402
from pipevision.transforms import make_T, rot_z  # noqa: E402

N = 13


def interleaved_median_times(
    fns: list[tuple[Callable[[], object], int]], rounds: int
) -> list[tuple[float, float]]:
    """Median (wall, CPU) time of one call of each function [s], the functions timed alternately.

    `fns` holds (function, calls per batch); each of `rounds` rounds times one batch of each in
    turn, so that all see the same machine: on a shared or throttled machine its speed drifts
    within seconds, and timing one after the other would put that drift into their ratios.
    """
    for fn, _ in fns:
        fn()  # warm-up
    wall: list[list[float]] = [[] for _ in fns]
    cpu: list[list[float]] = [[] for _ in fns]
    for _ in range(max(1, rounds)):
        for i, (fn, k) in enumerate(fns):
            t0, c0 = time.perf_counter(), time.process_time()
            for _ in range(k):
                fn()
            wall[i].append((time.perf_counter() - t0) / k)
            cpu[i].append((time.process_time() - c0) / k)
    return [(statistics.median(w), statistics.median(c)) for w, c in zip(wall, cpu, strict=True)]


def load_average() -> str:
    """The 1, 5 and 15 minute load averages of /proc/loadavg ('n/a' where there is none)."""
    try:
        with open("/proc/loadavg") as f:
            return " ".join(f.read().split()[:3])
    except OSError:
        return "n/a"


def generic_levels(seed: int = 0):
    rng = np.random.default_rng(seed)
    levels = [
        (rng.standard_normal((m, N)), rng.uniform(0.2, 1.0, m), rng.standard_normal(m))
        for m in (6, 7, 1, 1, 2, 3, 3, 7)
    ]
    return levels + [(np.eye(N), np.ones(N), np.zeros(N))]


def grasp_levels() -> dict[str, tuple[list, np.ndarray]]:
    """TPIK 1 and TPIK 2 hierarchies (and Sat limits) of the grasp at a mid-approach state."""
    model = UvmsModel.load()
    actions = maris_actions(model)
    kcl = KinematicControl(model, actions)
    T_grasp = model.kinematics(model.configuration(Q_ARM_GRASP, np.eye(4))).T("ee")
    c = model.configuration(0.5 * (Q_ARM_STOW + Q_ARM_GRASP), make_T(rot_z(0.2), [-0.3, 0.2, -0.1]))
    rng = np.random.default_rng(1)
    ctx = TaskContext(
        v_measured=0.05 * rng.standard_normal(6),
        T_world_grasp=T_grasp,
        p_world_target=T_grasp[:3, 3],
    )
    actions.set_action("grasp", -10.0)  # transition over: the grasp action alone
    kin = model.kinematics(c)
    levels = [lv.as_tpik() for lv in actions.evaluate(kin, ctx, 0.0)]
    final = (np.eye(N), np.ones(N), np.zeros(N))
    out = {}
    tops = {
        "TPIK 1": (kcl.underactuation_vehicle, kcl.limits_vehicle),
        "TPIK 2": (kcl.underactuation_arm, kcl.limits_arm),
    }
    for name, (top, limits) in tops.items():
        u = top.evaluate(kin, ctx)
        hier = [(u.J, u.a, u.xdot)] + levels + [final]
        out[name] = (hier, limits)
        dims = [J.shape[0] for J, _, _ in hier]
        act = [float(np.max(a)) for _, a, _ in hier]
        print(
            f"  {name} levels (dim: max activation): "
            + ", ".join(f"{d}: {a:.2f}" for d, a in zip(dims, act, strict=True))
        )
    return out


AGREEMENT = 1e-9  # max |tpik - tpik_literal| allowed (the tests hold them to 1e-9 too)


def skipped_levels(hier: list, lim: np.ndarray | None, eta: float) -> tuple[list[int], list[int]]:
    """The levels tpik_literal skips (`level_is_inactive`) and those tpik skips (-1 free DOFs).

    tpik may skip more: a level left with only frozen DOFs (X = 0) changes nothing either.
    """
    literal = [
        k for k, (J, a, _) in enumerate(hier) if level_is_inactive(activation_vector(a, len(J)))
    ]
    free = tpik_with_free_dofs(hier, N, eta=eta, limits=lim)[1]
    return literal, [k for k in range(len(hier)) if free[k] < 0]


def problem_sets() -> list[tuple[str, list, np.ndarray | None]]:
    rows = [("generic 13-DOF, dims 6,7,1,1,2,3,3,7 + final", generic_levels(), None)]
    print("grasp hierarchy on the UVMS model:")
    for name, (hier, lim) in grasp_levels().items():
        rows.append((f"grasp {name}, as evaluated, Sat on", hier, lim))
        # every action level half active, as in the middle of an action change
        forced = hier[:1] + [(J, np.full_like(a, 0.5), x) for J, a, x in hier[1:-1]] + hier[-1:]
        rows.append((f"grasp {name}, every level at activation 0.5, Sat on", forced, lim))
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--solves", type=int, default=2000, help="tpik solves per measurement")
    args = parser.parse_args()
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
    print(f"load average at the start (/proc/loadavg): {load_average()}")
    rows = problem_sets()
    ours = KclConfig().eta
    etas = [(1.0, "1 (the lab's)"), (ours, f"{ours:g} (ours)")]
    batch, plain_batch = 50, 10
    rounds = max(1, args.solves // batch)
    table, failed = [], []
    print("\nlevels skipped (0-based) by tpik_literal / by tpik:")
    for label, hier, lim in rows:
        fns: list[tuple[Callable[[], object], int]] = []
        errs = []
        for eta, name in etas:
            literal, fast = skipped_levels(hier, lim, eta)
            if not set(literal) <= set(fast):
                failed.append(f"{label}, eta {name}: tpik_literal skips {literal}, tpik {fast}")
            print(f"  {label}, eta {name}: {literal} / {fast} of {len(hier)} levels")
            ref = tpik_literal(hier, N, eta=eta, limits=lim)
            errs.append(float(np.abs(tpik(hier, N, eta=eta, limits=lim) - ref).max()))
            fns.append((lambda h=hier, li=lim, e=eta: tpik(h, N, eta=e, limits=li), batch))
            fns.append(
                (lambda h=hier, li=lim, e=eta: tpik_literal(h, N, eta=e, limits=li), plain_batch)
            )
        times = interleaved_median_times(fns, rounds)
        for i, (_, name) in enumerate(etas):
            fast_t, plain_t = times[2 * i][1], times[2 * i + 1][1]
            table.append((label, name, fast_t, plain_t, fast_t / plain_t, errs[i]))
            if not errs[i] <= AGREEMENT:
                failed.append(f"{label}, eta {name}: max |diff| {errs[i]:.1e} > {AGREEMENT:g}")
    print(
        f"\nmedian CPU time of one TPIK solve, one core: {rounds} rounds, each a batch of {batch} "
        f"tpik and one of {plain_batch} tpik_literal solves, the four (two solvers x two etas) of "
        "a problem set alternating;\nratio: tpik / tpik_literal (the comparison; times [ms] only "
        "as indication); agreement: max |tpik - tpik_literal| over rho\n"
    )
    print("| problem set | eta | tpik [ms] | tpik_literal [ms] | ratio | agreement |")
    print("|---|---|---|---|---|---|")
    for label, name, fast_t, plain_t, ratio, err in table:
        print(
            f"| {label} | {name} | {fast_t * 1e3:.3f} | {plain_t * 1e3:.3f} | {ratio:.3f} "
            f"| {err:.1e} |"
        )
    print()
    for _, name in etas:
        r = [row[4] for row in table if row[1] == name]
        print(f"ratio at eta {name}: {min(r):.3f}-{max(r):.3f} over {len(rows)} problem sets")
    print(f"load average at the end (/proc/loadavg): {load_average()}")
    if failed:
        raise SystemExit("tpik and tpik_literal disagree:\n" + "\n".join(failed))


if __name__ == "__main__":
    main()
