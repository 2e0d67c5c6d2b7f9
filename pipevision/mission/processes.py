r"""The grasp as three processes on loopback: plant + renderer, vision stream, controller.

`run_demo_processes` starts `python -m pipevision.mission.processes plant|vision|control` as
subprocesses on free loopback ports, merges their JSON-line output into one progress line and
one summary, waits for the controller to finish and stops the others by PID.

Run one part by hand (the `pipevision control`, `sim plant` and `stream sim:EP` commands call the
same functions):

    python -m pipevision.mission.processes plant --bind tcp://127.0.0.1:6000 \\
        --refs tcp://127.0.0.1:6002
    python -m pipevision.mission.processes vision --frames tcp://127.0.0.1:6000 \\
        --bind tcp://127.0.0.1:6001
    python -m pipevision.mission.processes control --poses tcp://127.0.0.1:6001 \\
        --state tcp://127.0.0.1:6000 --bind tcp://127.0.0.1:6002
"""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any, TextIO

from pipevision.mission.conditions import DEFAULT_CONDITION
from pipevision.mission.trial import TrialConfig


def run_vision(frames: str, bind: str, condition: str, trial: TrialConfig) -> dict[str, Any]:
    """`pipevision stream sim:FRAMES --endpoint BIND`: the pipeline on the plant's frames."""
    from pipevision.io.frame_stream import SimSource
    from pipevision.io.stream import PosePublisher
    from pipevision.io.stream_run import run_stream
    from pipevision.mission.conditions import get_condition
    from pipevision.mission.loop import _renderer
    from pipevision.mission.perception import PipelinePerception
    from pipevision.sim.render_cli import DEFAULT_CALIB

    cond = get_condition(condition)
    rig = _renderer(
        str(DEFAULT_CALIB), trial.image_scale, cond.water, trial.pipe_segments, trial.supersample
    ).out_rig
    process = PipelinePerception(rig)._process
    source = SimSource(frames, idle_timeout_s=10.0)
    with PosePublisher(bind) as pub:
        print(json.dumps({"poses": pub.endpoint}), flush=True)
        stats = run_stream(source, process, pub)
    source.close()
    return {
        "frames": stats.frames,
        "valid": stats.valid,
        "latency_median_s": stats.latency_median_s,
    }


def free_endpoint() -> str:
    """A tcp://127.0.0.1:PORT endpoint on a currently free port."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return f"tcp://127.0.0.1:{s.getsockname()[1]}"


def _spawn(args: list[str]) -> subprocess.Popen:
    env = dict(os.environ)
    return subprocess.Popen(
        [sys.executable, "-m", "pipevision.mission.processes", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
        env=env,
    )


def stop_pid(proc: subprocess.Popen, timeout_s: float = 5.0) -> None:
    """SIGTERM the process by its PID, SIGKILL if it has not ended after `timeout_s`."""
    if proc.poll() is None:
        os.kill(proc.pid, signal.SIGTERM)
        try:
            proc.wait(timeout_s)
        except subprocess.TimeoutExpired:
            os.kill(proc.pid, signal.SIGKILL)
            proc.wait(timeout_s)


def _reader(proc: subprocess.Popen, name: str, lines: dict[str, list[dict]]) -> threading.Thread:
    def read() -> None:
        assert proc.stdout is not None
        for raw in proc.stdout:
            try:
                lines[name].append(json.loads(raw))
            except ValueError:
                continue

    th = threading.Thread(target=read, daemon=True)
    th.start()
    return th


def _common(condition: str, seed: int, scale: float) -> list[str]:
    return ["--condition", condition, "--seed", str(seed), "--scale", str(scale)]


def start_parts(
    seed: int, scale: float, condition: str, rate: float
) -> tuple[dict[str, subprocess.Popen], dict[str, list[dict]], list[threading.Thread]]:
    """Start plant, vision and controller on free loopback ports; their JSON lines."""
    state, poses, refs = free_endpoint(), free_endpoint(), free_endpoint()
    common = _common(condition, seed, scale)
    lines: dict[str, list[dict]] = {"plant": [], "vision": [], "control": []}
    procs = {
        "plant": _spawn(["plant", "--bind", state, "--refs", refs, "--rate", str(rate), *common]),
        "vision": _spawn(["vision", "--frames", state, "--bind", poses, *common]),
        "control": _spawn(["control", "--poses", poses, "--state", state, "--bind", refs, *common]),
    }
    return procs, lines, [_reader(p, n, lines) for n, p in procs.items()]


def run_demo_processes(
    out: str | Path = "out/demo",
    seed: int = 0,
    scale: float = 0.5,
    condition: str = DEFAULT_CONDITION,
    rate: float = 0.25,
    stream: TextIO | None = None,
    timeout_s: float = 1800.0,
) -> str:
    """`pipevision demo --processes`: the demo's grasp with three processes; the summary text.

    Args:
        out: output folder (the summary is written there as processes.json).
        seed: the trial's seed.
        scale: image scale (as `pipevision demo --scale`).
        condition: the mission condition.
        rate: plant seconds per wall second (below 1 when vision and control cannot keep up).
        stream: where the progress line goes (default stderr).
        timeout_s: wall-clock bound of the whole run [s].
    """
    stream = stream if stream is not None else sys.stderr
    procs, lines, readers = start_parts(seed, scale, condition, rate)
    wall0 = time.monotonic()
    try:
        while procs["control"].poll() is None and time.monotonic() - wall0 < timeout_s:
            time.sleep(0.5)
            prog = [d["progress"] for d in lines["control"] if "progress" in d]
            if prog:
                p = prog[-1]
                text = f"t = {p['t']:5.1f} s  {p['phase']:9s}  pairs {p['pairs']}"
                stream.write("\r" + f"{text}  (wall {time.monotonic() - wall0:5.1f} s)".ljust(90))
                stream.flush()
    finally:
        for name in ("control", "vision", "plant"):
            stop_pid(procs[name])
        for th in readers:
            th.join(2.0)
    stream.write("\n")
    ctrl = next((d["summary"] for d in lines["control"] if "summary" in d), None)
    plant = next((d["summary"] for d in lines["plant"] if "summary" in d), None)
    doc = {"control": ctrl, "plant": plant, "pids": {n: p.pid for n, p in procs.items()}}
    Path(out).mkdir(parents=True, exist_ok=True)
    (Path(out) / "processes.json").write_text(json.dumps(doc, indent=1))
    return format_summary(ctrl, plant, condition, seed, scale)


def format_summary(
    ctrl: dict[str, Any] | None,
    plant: dict[str, Any] | None,
    condition: str,
    seed: int,
    scale: float,
) -> str:
    """One summary of the controller's and the plant's JSON summaries."""
    head = f"condition {condition} (seed {seed}), three processes, image scale {scale}"
    if ctrl is None or plant is None:
        missing = "controller" if ctrl is None else "plant"
        return f"{head}\nFAILED: the {missing} gave no summary (it crashed or was killed)"
    outcome = "SUCCESS" if ctrl["success"] else f"FAILED ({ctrl['reason']})"

    def s(x: float) -> str:
        return "-" if x is None or math.isnan(x) else f"{x:.1f} s"

    lat = plant.get("latency", {})
    links = ", ".join(
        f"{k.replace('_to_', ' -> ')} {v[0] * 1e3:.0f} ms (p95 {v[1] * 1e3:.0f})"
        for k, v in lat.items()
    )
    return (
        f"{head}\n{outcome}: detected {s(ctrl['t_detected_s'])}, closing {s(ctrl['t_close_s'])}, "
        f"grasped {s(ctrl['t_grasped_s'])}, end {s(ctrl['t_end_s'])}; ee-to-axis error at "
        f"closure {plant['ee_error_m'] * 100:.1f} cm, "
        f"{math.degrees(plant['ee_angle_rad']):.1f} deg; "
        f"poses {ctrl['poses_accepted']} ({ctrl['poses_dropped']} dropped), held steps "
        f"{ctrl['held_steps']}, plant steps on zero references {plant['stale_steps']}\n"
        f"latency (wall): {links or '-'}"
    )


def main(argv: list[str] | None = None) -> int:
    """Entry of `python -m pipevision.mission.processes {plant,vision,control,demo}`."""
    ap = argparse.ArgumentParser(prog="python -m pipevision.mission.processes")
    sub = ap.add_subparsers(dest="part", required=True)
    parts = {n: sub.add_parser(n) for n in ("plant", "vision", "control", "demo")}
    for p in parts.values():
        p.add_argument("--condition", default=DEFAULT_CONDITION)
        p.add_argument("--seed", type=int, default=0)
        p.add_argument("--scale", type=float, default=0.5)
    parts["plant"].add_argument("--bind", required=True)
    parts["plant"].add_argument("--refs", required=True)
    parts["plant"].add_argument("--rate", type=float, default=1.0)
    parts["plant"].add_argument("--truth-poses", default=None)
    parts["vision"].add_argument("--frames", required=True)
    parts["vision"].add_argument("--bind", required=True)
    for flag in ("--poses", "--state", "--bind"):
        parts["control"].add_argument(flag, required=True)
    parts["control"].add_argument("--stale-abort", type=float, default=3.0)
    parts["demo"].add_argument("--out", default="out/demo")
    parts["demo"].add_argument("--rate", type=float, default=0.25)
    a = ap.parse_args(argv)
    trial = TrialConfig(seed=a.seed, image_scale=a.scale)
    if a.part == "plant":
        from pipevision.sim.plant_process import PlantProcessConfig, run_plant

        run_plant(
            a.bind, a.refs, a.condition, trial, PlantProcessConfig(rate=a.rate), a.truth_poses
        )
    elif a.part == "vision":
        run_vision(a.frames, a.bind, a.condition, trial)
    elif a.part == "control":
        from pipevision.mission.adapter import AdapterConfig, run_control

        summary = run_control(
            a.poses, a.state, a.bind, a.condition, trial, AdapterConfig(stale_abort_s=a.stale_abort)
        )
        return 0 if summary["success"] else 1
    else:
        print(run_demo_processes(a.out, a.seed, a.scale, a.condition, a.rate))
    return 0


if __name__ == "__main__":
    sys.exit(main())
