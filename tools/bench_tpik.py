"""Benchmark one full iCAT TPIK solve for the 13-DOF UVMS (7 arm joints + 6 vehicle DOFs).

Prints, per hierarchy, the median time of one solve of the project's `tpik` (the compiled kernel of
`pipevision.control.tpik_kernel`) and of the plain numpy reference `tpik_literal` (the literal n x n
recursion: `icat_pinv` twice per level whose activations are not all 0, SVDs of 13 x 13 matrices;
levels at activation 0 are skipped, as `tpik` skips them) on the same hierarchy, and the ratio of
their CPU times, at two settings of eta, the weight of the higher-priority term:
- eta 1, the value the lab's C++ (GRAAL-Lab tpik) has fixed in its iCAT level;
- the project's eta, `KclConfig.eta` (pipevision/control/kcl.py, the default of `tpik`).
The four (tpik and tpik_literal at either eta) are timed in alternating batches in the same run, so
that every ratio compares things timed side by side. One core: the process is pinned to one CPU and
BLAS to one thread. The ratio uses CPU time (time.process_time), the steadier measure on a shared
machine. Everything printed is measured in this run; the bench builds and times no C++. Hierarchies:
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

from pipevision.control.icat import tpik, tpik_literal, tpik_with_free_dofs  # noqa: E402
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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--solves", type=int, default=2000, help="tpik solves per measurement")
    args = parser.parse_args()
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
    print(f"load average at the start (/proc/loadavg): {load_average()}")
    rows = [("generic 13-DOF, dims 6,7,1,1,2,3,3,7 + final", generic_levels(), None)]
    print("grasp hierarchy on the UVMS model:")
    for name, (hier, lim) in grasp_levels().items():
        rows.append((f"grasp {name}, as evaluated, Sat on", hier, lim))
        # every action level half active, as in the middle of an action change
        forced = hier[:1] + [(J, np.full_like(a, 0.5), x) for J, a, x in hier[1:-1]] + hier[-1:]
        rows.append((f"grasp {name}, every level at activation 0.5, Sat on", forced, lim))
    ours = KclConfig().eta
    etas = [(1.0, "1 (the lab's)"), (ours, f"{ours:g} (ours)")]
    batch, plain_batch = 50, 10
    rounds = max(1, args.solves // batch)
    print(
        f"\nmedian time of one TPIK solve, one core: {rounds} rounds, each a batch of {batch} tpik "
        f"and one of {plain_batch} tpik_literal solves\nat eta 1 and at eta {ours:g} "
        "(ours, KclConfig.eta), the four alternating; ratio: tpik / tpik_literal CPU time"
    )
    worst = {eta: 0.0 for eta, _ in etas}
    best = {eta: np.inf for eta, _ in etas}
    for label, hier, lim in rows:
        zero = sum(not np.any(np.asarray(a) > 0.0) for _, a, _ in hier)
        skipped = int(np.count_nonzero(tpik_with_free_dofs(hier, N, limits=lim)[1] < 0))
        fns: list[tuple[Callable[[], object], int]] = []
        errs = []
        for eta, _ in etas:
            ref = tpik_literal(hier, N, eta=eta, limits=lim)
            errs.append(float(np.abs(tpik(hier, N, eta=eta, limits=lim) - ref).max()))
            fns.append((lambda h=hier, li=lim, e=eta: tpik(h, N, eta=e, limits=li), batch))
            fns.append(
                (lambda h=hier, li=lim, e=eta: tpik_literal(h, N, eta=e, limits=li), plain_batch)
            )
        times = interleaved_median_times(fns, rounds)
        print(
            f"\n{label}: {len(hier)} levels, {zero} at activation 0; "
            f"levels skipped: tpik_literal {zero}, tpik {skipped}\n"
            "  eta             tpik wall/CPU [ms]  literal wall/CPU [ms]  ratio (CPU)  max |diff|"
        )
        for i, (eta, name) in enumerate(etas):
            fast, plain = times[2 * i], times[2 * i + 1]
            ratio = fast[1] / plain[1]
            worst[eta] = max(worst[eta], ratio)
            best[eta] = min(best[eta], ratio)
            print(
                f"  {name:15s} {fast[0] * 1e3:7.3f} {fast[1] * 1e3:7.3f}"
                f"       {plain[0] * 1e3:7.3f} {plain[1] * 1e3:7.3f}      {ratio:6.3f}"
                f"      {errs[i]:.1e}"
            )
    print()
    for eta, name in etas:
        print(f"ratio at eta {name}: {best[eta]:.3f}-{worst[eta]:.3f} over {len(rows)} hierarchies")
    print(f"load average at the end (/proc/loadavg): {load_average()}")


if __name__ == "__main__":
    main()
