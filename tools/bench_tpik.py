"""Benchmark one full iCAT TPIK solve for the 13-DOF UVMS (7 arm joints + 6 vehicle DOFs).

Prints the median time per solve, on one core (the process is pinned to one CPU and BLAS to one
thread), of:
- the generic hierarchy of the issue: dense random Jacobians of dims 6, 7, 1, 1, 2, 3, 3, 7 plus
  the final level (I, I, 0), activations uniform in [0.2, 1] (nothing to exploit);
- the MARIS grasp action's full hierarchy on the UVMS model (underactuation on top, then joint
  limits, manipulability, occlusion, camera centering, ee position, ee orientation, arm shape,
  final), TPIK 1 and TPIK 2, at a mid-approach configuration with the activations it has there,
  and with every level below the top forced to activation 0.5 (all active, as mid-transition);
- for scale, the literal n x n recursion (`icat_pinv` twice per level, SVD of 13 x 13 matrices).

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

from pipevision.control.icat import icat_pinv, tpik  # noqa: E402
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


def tpik_literal(levels, n):
    """The recursion written with `icat_pinv`, n x n everywhere (no saturation)."""
    eye = np.eye(n)
    rho, Q = np.zeros(n), eye
    for J, A, xdot in levels:
        X = J @ Q
        W = X @ icat_pinv(X, A, Q)
        T = icat_pinv(X, A, eye)
        rho = rho + Q @ T @ W @ (xdot - J @ rho)
        Q = Q @ (eye - T @ X)
    return rho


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
    rows = []
    gen = generic_levels()
    rows.append(("generic 13-DOF, dims 6,7,1,1,2,3,3,7 + final", lambda: tpik(gen, N)))
    print("grasp hierarchy on the UVMS model:")
    grasp = grasp_levels()
    for name, (hier, lim) in grasp.items():
        rows.append(
            (f"grasp {name}, as evaluated, Sat on", lambda h=hier, li=lim: tpik(h, N, limits=li))
        )
        # every action level half active, as in the middle of an action change
        forced = hier[:1] + [(J, np.full_like(a, 0.5), x) for J, a, x in hier[1:-1]] + hier[-1:]
        rows.append(
            (
                f"grasp {name}, every level at activation 0.5, Sat on",
                lambda h=forced, li=lim: tpik(h, N, limits=li),
            )
        )
    rows.append(("literal n x n recursion (icat_pinv, SVD), generic", lambda: tpik_literal(gen, N)))
    print(f"\nmedian time of one TPIK solve, one core, {args.solves} solves each:")
    print("   wall [ms]   CPU [ms]")
    for label, fn in rows:
        solves = args.solves if "literal" not in label else max(200, args.solves // 5)
        wall, cpu = median_time(fn, solves)
        print(f"  {wall * 1e3:9.3f}  {cpu * 1e3:9.3f}  {label}")
    print("\ntarget: <= 0.5 ms per solve (lab C++/Eigen -O3: about 0.29 ms on the generic case)")


if __name__ == "__main__":
    main()
