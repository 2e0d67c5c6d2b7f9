r"""The grasp as three processes on loopback: plant + renderer, vision stream, controller.

`run_demo_processes` (`pipevision demo --processes`) starts the three parts through the public
command line (`python -m pipevision ...`) as subprocesses on free loopback ports, merges their
output into one progress line and one summary, waits for the controller to finish and stops the
others by PID. The same three commands run the parts by hand, on one machine or on three:

    pipevision sim plant --bind tcp://127.0.0.1:6000 --refs tcp://127.0.0.1:6002 --rate 0.25
    pipevision stream sim:tcp://127.0.0.1:6000 --endpoint tcp://127.0.0.1:6001
    pipevision control --poses tcp://127.0.0.1:6001 --state tcp://127.0.0.1:6000 \\
        --bind tcp://127.0.0.1:6002

(the same --seed, --scale and --condition for the plant and the controller, and the plant's
--scale for the stream).
"""

from __future__ import annotations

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


def free_endpoint() -> str:
    """A tcp://127.0.0.1:PORT endpoint on a currently free port."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return f"tcp://127.0.0.1:{s.getsockname()[1]}"


def pipevision_command(*args: str) -> list[str]:
    """The argv that runs `pipevision ARGS...` with this interpreter (`python -m pipevision`)."""
    return [sys.executable, "-m", "pipevision", *args]


def _spawn(args: list[str]) -> subprocess.Popen:
    return subprocess.Popen(
        pipevision_command(*args),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=dict(os.environ),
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


Lines = dict[str, list[dict[str, Any]]]


def stop_parts(procs: dict[str, subprocess.Popen], readers: list[threading.Thread]) -> None:
    """Stop the parts by PID: the controller, the plant, then the vision stream.

    The plant prints its summary on SIGTERM; the vision stream ends on its own once the plant's
    frames stop (printing its statistics line), or is stopped too.
    """
    stop_pid(procs["control"])
    stop_pid(procs["plant"])
    try:
        procs["vision"].wait(8.0)
    except subprocess.TimeoutExpired:
        pass
    stop_pid(procs["vision"])
    for th in readers:
        th.join(2.0)


def _reader(proc: subprocess.Popen, name: str, lines: Lines) -> list[threading.Thread]:
    """Threads collecting a part's stdout (JSON lines; other text as {"text": ...}) and stderr."""

    def read_out() -> None:
        assert proc.stdout is not None
        for raw in proc.stdout:
            try:
                doc = json.loads(raw)
            except ValueError:
                doc = None
            lines[name].append(doc if isinstance(doc, dict) else {"text": raw.rstrip()})

    def read_err() -> None:
        assert proc.stderr is not None
        for raw in proc.stderr:
            lines[name].append({"stderr": raw.rstrip()})

    threads = [threading.Thread(target=f, daemon=True) for f in (read_out, read_err)]
    for th in threads:
        th.start()
    return threads


def start_parts(
    seed: int,
    scale: float,
    condition: str,
    rate: float,
    start: str | None = None,
    end_at_grasp: bool = False,
) -> tuple[dict[str, subprocess.Popen], Lines, list[threading.Thread]]:
    """Start plant, vision and controller on free loopback ports; their output lines.

    `start` ("survey", "over_pipe" or None: the condition's) goes to the plant and the
    controller, `end_at_grasp` to the controller (`pipevision sim trial`'s flags).
    """
    state, poses, refs = free_endpoint(), free_endpoint(), free_endpoint()
    common = ["--condition", condition, "--seed", str(seed), "--scale", str(scale)]
    common += [] if start is None else ["--start", start]
    lines: Lines = {"plant": [], "vision": [], "control": []}
    vision = [f"sim:{state}", "--endpoint", poses, "--scale", str(scale), "--start-delay", "0"]
    procs = {
        "plant": _spawn(["sim", "plant", "--bind", state, "--refs", refs, "--rate", str(rate),
                         *common]),
        "vision": _spawn(["stream", *vision, "--idle-timeout", "2"]),
        "control": _spawn(["control", "--poses", poses, "--state", state, "--bind", refs,
                           *common, *(["--end-at-grasp"] if end_at_grasp else [])]),
    }  # fmt: skip
    threads = [th for n, p in procs.items() for th in _reader(p, n, lines)]
    return procs, lines, threads


def _last(lines: list[dict[str, Any]], key: str) -> Any:
    return next((d[key] for d in reversed(lines) if key in d), None)


def run_demo_processes(
    out: str | Path = "out/demo",
    seed: int = 0,
    scale: float = 0.5,
    condition: str = DEFAULT_CONDITION,
    rate: float = 0.25,
    stream: TextIO | None = None,
    timeout_s: float = 1800.0,
    start: str | None = None,
    end_at_grasp: bool = False,
    record: bool = True,
) -> tuple[str, bool]:
    """`pipevision demo --processes`: the demo's grasp with three processes.

    Returns:
        The summary text, and whether the grasp succeeded.

    Args:
        out: output folder (the summary is written there as processes.json).
        seed: the trial's seed.
        scale: image scale (as `pipevision demo --scale`).
        condition: the mission condition.
        rate: plant seconds per wall second (below 1 when vision and control cannot keep up).
        stream: where the progress line goes (default stderr).
        timeout_s: wall-clock bound of the whole run [s].
        start: "survey", "over_pipe" or None (the condition's start).
        end_at_grasp: success once the pipe is held (no lift and transport).
        record: also write OUT/processes.rrd, each link's latency per pose (rerun).
    """
    stream = stream if stream is not None else sys.stderr
    procs, lines, readers = start_parts(seed, scale, condition, rate, start, end_at_grasp)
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
        stop_parts(procs, readers)
    stream.write("\n")
    ctrl, plant = _last(lines["control"], "summary"), _last(lines["plant"], "summary")
    vision = _last(lines["vision"], "text")
    errors = {n: _last(ls, "stderr") for n, ls in lines.items() if _last(ls, "stderr")}
    if ctrl is None and time.monotonic() - wall0 >= timeout_s:
        errors["control"] = f"stopped at the wall-clock bound of {timeout_s:.0f} s"
    doc = {
        "control": ctrl,
        "plant": plant,
        "vision": vision,
        "errors": errors,
        "pids": {n: p.pid for n, p in procs.items()},
    }
    Path(out).mkdir(parents=True, exist_ok=True)
    if record and plant is not None:
        from pipevision.mission.plant_process import record_latency

        rrd = record_latency(plant.get("chain_ns", []), Path(out) / "processes.rrd")
        doc["recording"] = str(rrd)
    (Path(out) / "processes.json").write_text(json.dumps(doc, indent=1))
    text = format_summary(ctrl, plant, condition, seed, scale, vision, errors)
    if "recording" in doc:
        text += f"\nrecording: {doc['recording']} (latency per link; pipevision view --web)"
    return text, bool(ctrl is not None and ctrl["success"])


def format_summary(
    ctrl: dict[str, Any] | None,
    plant: dict[str, Any] | None,
    condition: str,
    seed: int,
    scale: float,
    vision: str | None = None,
    errors: dict[str, str] | None = None,
) -> str:
    """One summary of the controller's, the plant's and the vision stream's outputs."""
    head = f"condition {condition} (seed {seed}), three processes, image scale {scale}"
    if ctrl is None or plant is None:
        missing = "controller" if ctrl is None else "plant"
        why = "".join(f"\n  {n}: {e}" for n, e in (errors or {}).items())
        return f"{head}\nFAILED: the {missing} gave no summary (it crashed or was killed){why}"
    outcome = "SUCCESS" if ctrl["success"] else f"FAILED ({ctrl['reason']})"

    def num(x: float | None, scale: float = 1.0, fmt: str = ".1f", unit: str = " s") -> str:
        """A summary's number (null where the part had none: JSON has no NaN) as text."""
        return "-" if x is None or math.isnan(x) else f"{x * scale:{fmt}}{unit}"

    s = num
    lat = plant.get("latency", {})
    links = ", ".join(
        f"{k.replace('_to_', ' -> ')} {num(v[0], 1e3, '.0f', ' ms')} "
        f"(p95 {num(v[1], 1e3, '.0f', '')})"
        for k, v in lat.items()
    )
    return (
        f"{head}\n{outcome}: detected {s(ctrl['t_detected_s'])}, closing {s(ctrl['t_close_s'])}, "
        f"grasped {s(ctrl['t_grasped_s'])}, end {s(ctrl['t_end_s'])}; ee-to-axis error at "
        f"closure {num(plant['ee_error_m'], 100.0, '.1f', ' cm')}, "
        f"{num(plant['ee_angle_rad'], 180.0 / math.pi, '.1f', ' deg')}; "
        f"poses {ctrl['poses_accepted']} ({ctrl['poses_dropped']} dropped), held steps "
        f"{ctrl['held_steps']}, plant steps on zero references {plant['stale_steps']}\n"
        f"vision stream: {vision or '-'}\n"
        f"latency (wall): {links or '-'}"
    )
