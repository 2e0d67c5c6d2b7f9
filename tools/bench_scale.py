"""Benchmark campaigns on Dask: trials per minute with 1 and 2 workers, and the per-task overhead.

In one run: two LocalClusters (worker processes with one thread each, no dashboard), of 1 and
of 2 workers, alternately (`--rounds`) running the same trials through `pipevision.runs.cluster`
(one task per trial, the `WarmState` plugin, `as_completed`), the path of `sim campaign
--scheduler`. Each worker runs `--per-worker` trials: the 1-worker run takes seeds 0..k-1, the
2-worker run every seed twice, so both do the same work per worker. The clock starts once the
workers are warm and stops at the last result.

- efficiency = rate(2 workers) / (2 x rate(1 worker)); target >= 0.85 on a 2-core machine that
  nothing else uses (on a shared one it says how much of a second core the run got);
- overhead: the round trip of an empty task (submit -> result, median of 50) as a fraction of a
  task's wall time; and the 1-worker run's wall time not spent inside the task bodies, per task
  (scheduling, sending the task and its result), as a fraction of a task. Target <= 2 %.

The mean CPU time of a task, beside its wall time, tells the machine's other load apart from
contention between the workers: the same CPU time with 1 and 2 workers and a longer wall time
means the workers waited for cores that other processes held.

Trials: truth perception, 162x120 (--scale 0.125), started over the pipe, ending at the grasp
(`sim campaign --start over_pipe --end-at-grasp`); `--quick`: timeouts of 2 s of simulated time
(a trial of about 2.5 s simulated).

Usage: PYTHONPATH=. .venv/bin/python tools/bench_scale.py [--per-worker 2] [--rounds 2] [--quick]
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"  # the workers inherit it: one BLAS thread per worker process

import argparse  # noqa: E402
import statistics  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402
from contextlib import ExitStack  # noqa: E402

from distributed import LocalCluster  # noqa: E402

from pipevision.mission.conditions import started  # noqa: E402
from pipevision.mission.trial import TrialConfig, TrialResult  # noqa: E402
from pipevision.runs.campaign import _run_one, _warm  # noqa: E402
from pipevision.runs.cluster import _call, connect, run_tasks  # noqa: E402


def _noop() -> None:
    return None


def _timed_trial(cond, config: TrialConfig) -> tuple[TrialResult, float, float]:
    """A trial, the wall and the CPU time of the whole task body (building the trial included)."""
    t, c = time.perf_counter(), time.process_time()
    result = _run_one(cond, config)
    return result, time.perf_counter() - t, time.process_time() - c


def timed(client, jobs: list) -> dict:
    """Run `jobs` on `client`'s warm workers: wall, rate and the task bodies' times."""
    t0 = time.perf_counter()
    out = [r for _, r in run_tasks(client, _timed_trial, jobs)]
    wall = time.perf_counter() - t0
    return {
        "trials": len(out),
        "wall_s": wall,
        "per_min": 60.0 * len(out) / wall,
        "task_s": statistics.mean(t for _, t, _ in out),
        "cpu_s": statistics.mean(c for _, _, c in out),
        "inside_s": sum(t for _, t, _ in out),
    }


def round_trip(client) -> float:
    """Median submit -> result time of an empty task [s] (50 of them)."""
    rt = []
    for _ in range(50):
        t = time.perf_counter()
        client.submit(_call, _noop, (), pure=False).result()
        rt.append(time.perf_counter() - t)
    return statistics.median(rt)


def main() -> None:
    warnings.filterwarnings("ignore", "Port 8787 is already in use")  # the schedulers' http server
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--per-worker", type=int, default=2, help="trials per worker (2)")
    ap.add_argument("--quick", action="store_true", help="trials of ~2.5 s simulated time")
    ap.add_argument("--rounds", type=int, default=2, help="1- and 2-worker runs, alternated (2)")
    args = ap.parse_args()
    quick = dict(survey_timeout_s=2.0, grasp_timeout_s=2.0, abort_s=0.5) if args.quick else {}
    config = TrialConfig(image_scale=0.125, end_at_grasp=True, **quick)
    cond = started("dvl_filtered_compensation", "over_pipe")
    k = args.per_worker
    jobs = {
        w: [
            (cond, TrialConfig(**{**config.__dict__, "seed": s}))
            for s in range(k)
            for _ in range(w)
        ]
        for w in (1, 2)
    }  # the 2-worker run: every seed twice, the same work per worker
    rows: list[tuple[int, int, dict]] = []
    trips = {}
    with ExitStack() as stack:
        clients = {}
        for w in (1, 2):
            cl = stack.enter_context(
                LocalCluster(
                    n_workers=w, threads_per_worker=1, processes=True, dashboard_address=None
                )
            )
            clients[w] = stack.enter_context(connect(cl.scheduler_address, _warm, ([cond], config)))
            trips[w] = round_trip(clients[w])
        for i in range(args.rounds):  # alternate: the machine's load drifts between runs
            for w in (1, 2):
                rows.append((i, w, timed(clients[w], jobs[w])))
    effs, norm = [], []
    for i in range(args.rounds):
        one, two = (r for j, _, r in rows if j == i)
        effs.append(two["per_min"] / (2 * one["per_min"]))
        norm.append(effs[-1] * two["task_s"] / one["task_s"])
    ones = [r for _, w, r in rows if w == 1]
    outside = statistics.median(
        (r["wall_s"] - r["inside_s"]) / r["trials"] / r["task_s"] for r in ones
    )
    trip = trips[1] / statistics.median(r["task_s"] for r in ones)
    print(f"\nload average at the end: {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    print(
        "| round | workers | trials | wall [s] | trials / min | mean task wall [s] | "
        "mean task CPU [s] |"
    )
    print("|---|---|---|---|---|---|---|")
    for i, w, r in rows:
        print(
            f"| {i} | {w} | {r['trials']} | {r['wall_s']:.1f} | {r['per_min']:.2f} | "
            f"{r['task_s']:.2f} | {r['cpu_s']:.2f} |"
        )
    print(f"\nefficiency rate2 / (2 rate1) per round: {', '.join(f'{e:.2f}' for e in effs)}; "
          f"median {statistics.median(effs):.2f} (target >= 0.85)")  # fmt: skip
    print(f"the same with each run's mean task time taken out (how busy the workers were, "
          f"whatever the machine's speed): {', '.join(f'{e:.2f}' for e in norm)}")  # fmt: skip
    print(f"empty task round trip: {trips[1] * 1e3:.1f} ms (1 worker), {trips[2] * 1e3:.1f} ms "
          f"(2 workers); / a trial task: {trip:.2%} (target <= 2 %)")  # fmt: skip
    print(f"1-worker wall outside the task bodies, per task / task: {outside:.2%}")


if __name__ == "__main__":
    main()
