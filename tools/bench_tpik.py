"""Benchmark one full iCAT TPIK solve for the 13-DOF UVMS (7 arm joints + 6 vehicle DOFs).

Prints, per hierarchy, the median time of one solve of the project's `tpik` (the compiled kernel of
`pipevision.control.tpik_kernel`) and of the plain numpy reference `tpik_literal` (the literal n x n
recursion: `icat_pinv` twice per level, SVDs of 13 x 13 matrices) timed on the same hierarchy in the
same run, and their ratio. One core: the process is pinned to one CPU and BLAS to one thread. The
ratio uses CPU time (time.process_time), the steadier measure on a shared machine. Hierarchies:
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

from pipevision.control.icat import tpik, tpik_literal  # noqa: E402
from pipevision.control.kcl import KinematicControl  # noqa: E402
from pipevision.control.maris import Q_ARM_STOW, maris_actions  # noqa: E402
from pipevision.control.tasks import TaskContext  # noqa: E402
from pipevision.control.uvms import UvmsModel  # noqa: E402
from pipevision.robot import Q_ARM_GRASP  # noqa: E402
from pipevision.transforms import make_T, rot_z  # noqa: E402

N = 13


def median_time(fn: Callable[[], object], solves: int, batch: int = 50) -> tuple[float, float]:
    """Median wall and CPU time of one call [s], over `solves` calls timed in batches.

    The CPU time (time.process_time) leaves out the time the process waited for its core while
    other processes ran: on a shared machine it is the steadier measure of the work done.
    """
    fn()  # warm-up
    wall, cpu = [], []
    for _ in range(max(1, solves // batch)):
        t0, c0 = time.perf_counter(), time.process_time()
        for _ in range(batch):
            fn()
        wall.append((time.perf_counter() - t0) / batch)
        cpu.append((time.process_time() - c0) / batch)
    return statistics.median(wall), statistics.median(cpu)


def paired_median_times(
    fast: Callable[[], object], plain: Callable[[], object], solves: int, batch: int = 50
) -> tuple[tuple[float, float], tuple[float, float]]:
    """Median (wall, CPU) time of one call of `fast` and of `plain` [s], timed alternately.

    Batches of `batch` calls of `fast` alternate with batches of `batch // 5` calls of `plain`
    (`solves // batch` rounds), so that both see the same machine: on a shared or throttled
    machine its speed drifts within seconds, and timing one after the other puts that drift
    into the ratio.
    """
    fast()
    plain()  # warm-up
    nb = max(1, batch // 5)
    times: list[list[float]] = [[], [], [], []]
    for _ in range(max(1, solves // batch)):
        for fn, k, i in ((fast, batch, 0), (plain, nb, 2)):
            t0, c0 = time.perf_counter(), time.process_time()
            for _ in range(k):
                fn()
            times[i].append((time.perf_counter() - t0) / k)
            times[i + 1].append((time.process_time() - c0) / k)
    m = [statistics.median(t) for t in times]
    return (m[0], m[1]), (m[2], m[3])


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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--solves", type=int, default=2000, help="solves per measurement")
    args = parser.parse_args()
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
    rows = [("generic 13-DOF, dims 6,7,1,1,2,3,3,7 + final", generic_levels(), None)]
    print("grasp hierarchy on the UVMS model:")
    for name, (hier, lim) in grasp_levels().items():
        rows.append((f"grasp {name}, as evaluated, Sat on", hier, lim))
        # every action level half active, as in the middle of an action change
        forced = hier[:1] + [(J, np.full_like(a, 0.5), x) for J, a, x in hier[1:-1]] + hier[-1:]
        rows.append((f"grasp {name}, every level at activation 0.5, Sat on", forced, lim))
    print(
        f"\nmedian time of one TPIK solve, one core, {args.solves} solves each (literal: 1/5), "
        "batches of the two alternating:"
    )
    print("  tpik wall/CPU [ms]  literal wall/CPU [ms]  ratio (CPU)  hierarchy")
    worst = 0.0
    for label, hier, lim in rows:
        ref = tpik_literal(hier, N, limits=lim)
        err = float(np.abs(tpik(hier, N, limits=lim) - ref).max())
        fast, plain = paired_median_times(
            lambda h=hier, li=lim: tpik(h, N, limits=li),
            lambda h=hier, li=lim: tpik_literal(h, N, limits=li),
            args.solves,
        )
        ratio = fast[1] / plain[1]
        worst = max(worst, ratio)
        print(
            f"  {fast[0] * 1e3:7.3f} {fast[1] * 1e3:7.3f}"
            f"     {plain[0] * 1e3:7.3f} {plain[1] * 1e3:7.3f}        {ratio:6.3f}"
            f"     {label} (max |diff| {err:.1e})"
        )
    print(f"\nworst ratio {worst:.3f} (target <= 0.08: faster than the lab's C++ at 0.12-0.21)")


if __name__ == "__main__":
    main()
