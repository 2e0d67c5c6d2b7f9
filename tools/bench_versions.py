"""Two versions of pipevision side by side on the same frames: is a change as fast as before?

    .venv/bin/python tools/bench_versions.py --old e8f1a96 [--new .] [--n 20] [--repeats 3]

A shared machine's speed drifts between runs (3-4x between days, ~20% within minutes), so two
benchmark runs one after the other compare the machine, not the code. Here both versions run
at once, each in a worker process of its own (PYTHONPATH: its tree; `--old` a commit or branch
is checked out in a temporary git worktree, a folder is taken as it is), and are stepped frame
by frame: per-frame detection, then the tracked pipeline, the two versions in alternating
order, so both meet the same load. Frames: the approach of `bench_tracking.py` (1292x964, the
arm stowed, then reaching), rendered once by this tree. Each frame's least CPU time of the
thread over the repeats counts; the table gives the medians (tracked: from the third frame)
and new / old, per stage too.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

HERE = Path(__file__).resolve().parent
MODES = ("detect", "track")


def worker(frames_npz: str) -> int:
    """One version's pipelines, stepped by commands on stdin ("new", "<mode> <i>")."""
    import time

    import cv2

    import pipevision
    from pipevision.calib_files import load_stereo
    from pipevision.vision.frame import StereoFrame
    from pipevision.vision.pipeline import Pipeline, PipelineConfig

    try:  # the tracking settings' name before and after the layers of issue 27
        from pipevision.vision.line_tracking import LineTrackingConfig as Tracking

        key = "line_tracking"
    except ImportError:
        from pipevision.vision.tracking import TrackingConfig as Tracking  # type: ignore

        key = "tracking"
    cv2.setNumThreads(1)
    data = np.load(frames_npz)
    rig = load_stereo(Path(pipevision.__file__).parent.parent / "calib" / "sim")
    frames = [
        StereoFrame(data["left"][i], data["right"][i], int(i * 1e8), q_arm=data["q"][i],
                    gravity_cam=data["g"][i], seq=i, source="render", T_world_cam=data["T"][i])
        for i in range(len(data["left"]))
    ]  # fmt: skip
    pipes: dict[str, Any] = {}
    print(json.dumps({"n": len(frames), "at": pipevision.__file__}), flush=True)
    for line in sys.stdin:
        cmd = line.split()
        if cmd[0] == "new":
            pipes = {
                m: Pipeline(rig, PipelineConfig(**{key: Tracking(enabled=m == "track",
                                                                 use_motion=False)}))
                for m in MODES
            }  # fmt: skip
            print("{}", flush=True)
            continue
        c0 = time.thread_time()
        d = pipes[cmd[0]].process(frames[int(cmd[1])])
        cpu = (time.thread_time() - c0) * 1e3
        print(json.dumps({"cpu": cpu, "stages": d.times_ms}), flush=True)
    return 0


def render_frames(path: Path, n: int, seed: int) -> None:
    """The approach's frames (bench_tracking.render), saved for both workers."""
    sys.path.insert(0, str(HERE))
    from bench_tracking import render

    items = render(n, 1.0, seed, None)["pipe"]
    np.savez(
        path,
        left=np.array([it[0] for it in items]),
        right=np.array([it[1] for it in items]),
        q=np.array([it[2] for it in items]),
        g=np.array([it[3] for it in items]),
        T=np.array([it[4] for it in items]),
    )


def checkout(ref: str, tmp: Path) -> Path:
    """A folder holding version `ref`: the folder itself, or a temporary git worktree."""
    if Path(ref).is_dir():
        return Path(ref).resolve()
    where = tmp / "old"
    subprocess.run(["git", "-C", str(HERE.parent), "worktree", "add", "--detach", "-q",
                    str(where), ref], check=True)  # fmt: skip
    return where


def compare(trees: dict[str, Path], frames_npz: Path, repeats: int) -> dict[str, Any]:
    """Step both versions' workers frame by frame (module docstring); their medians."""
    procs = {
        name: subprocess.Popen(
            [sys.executable, str(Path(__file__).resolve()), "--worker", str(frames_npz)],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            text=True,
            cwd=tempfile.gettempdir(),
            env=dict(os.environ, PYTHONPATH=str(tree)),
        )  # fmt: skip
        for name, tree in trees.items()
    }

    def ask(name: str, cmd: str) -> dict[str, Any]:
        p = procs[name]
        assert p.stdin is not None
        p.stdin.write(cmd + "\n")
        p.stdin.flush()
        return reply_of(p, f"the {name} version's worker ended (see its error above)")

    try:
        ready = "a worker ended before it was ready (see its error above)"
        hello = {name: reply_of(p, ready) for name, p in procs.items()}
        n = min(h["n"] for h in hello.values())
        cpu = {(k, m): np.full((repeats, n), np.inf) for k in procs for m in MODES}
        stages: dict[str, dict[str, list[float]]] = {k: {} for k in procs}
        for r in range(repeats):
            for k in procs:
                ask(k, "new")
            for i in range(n):
                for m in MODES:
                    order = list(procs) if (i + r) % 2 == 0 else list(procs)[::-1]
                    for k in order:
                        out = ask(k, f"{m} {i}")
                        cpu[(k, m)][r, i] = out["cpu"]
                        if m == "track" and i >= 2:
                            for s, v in out["stages"].items():
                                stages[k].setdefault(s, []).append(v)
    finally:
        for p in procs.values():
            if p.stdin is not None:
                p.stdin.close()
            p.wait(timeout=30)
    med = {
        k: {m: float(np.median(cpu[(k, m)].min(axis=0)[2 if m == "track" else 0 :])) for m in MODES}
        for k in procs
    }
    return {"hello": hello, "median": med, "stages": stages}


def reply_of(p: subprocess.Popen[str], ended: str) -> dict[str, Any]:
    """A worker's next line, as JSON; RuntimeError(`ended`) when it has ended instead."""
    assert p.stdout is not None
    line = p.stdout.readline()
    if not line:
        raise RuntimeError(ended)
    return dict(json.loads(line))


def print_table(res: dict[str, Any]) -> None:
    """Per mode and per tracked stage: old, new and new / old."""
    med, st = res["median"], res["stages"]
    for k, h in res["hello"].items():
        print(f"{k}: {h['at']}")
    print(f"{'CPU per pair [ms]':24s} {'old':>8s} {'new':>8s} {'new/old':>8s}")
    for m in MODES:
        o, n = med["old"][m], med["new"][m]
        print(f"{m:24s} {o:8.2f} {n:8.2f} {n / o:8.3f}")
    o, n = med["old"]["track"] / med["old"]["detect"], med["new"]["track"] / med["new"]["detect"]
    print(f"{'tracked / detect':24s} {o:8.3f} {n:8.3f} {n / o:8.3f}")
    print("tracked frames' stages (wall, median ms):")
    for s in sorted(set(st["old"]) | set(st["new"])):
        o, n = (float(np.median(st[k].get(s, [np.nan]))) for k in ("old", "new"))
        print(f"  {s:22s} {o:8.2f} {n:8.2f}")


def main(argv: list[str] | None = None) -> int:
    """Run the comparison."""
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--old", help="commit, branch or folder of the version compared against")
    p.add_argument("--new", default=str(HERE.parent), help="folder of the new version (this)")
    p.add_argument("--n", type=int, default=20, help="frames of the approach")
    p.add_argument("--repeats", type=int, default=3, help="passes over the frames")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--worker", help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.worker:
        return worker(args.worker)
    if not args.old:
        p.error("--old is required")
    with tempfile.TemporaryDirectory() as tmp:
        old = checkout(args.old, Path(tmp))
        try:
            npz = Path(tmp) / "frames.npz"
            render_frames(npz, args.n, args.seed)
            res = compare({"old": old, "new": Path(args.new).resolve()}, npz, args.repeats)
        finally:
            if old == Path(tmp) / "old":
                subprocess.run(["git", "-C", str(HERE.parent), "worktree", "remove", "--force",
                                str(old)], check=False)  # fmt: skip
        print_table(res)
    return 0


if __name__ == "__main__":
    sys.exit(main())
