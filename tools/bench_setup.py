"""Set-up time on a fresh machine: the locked uv sync against a plain pip install, same run.

Each mode starts from a clean clone of HEAD in a temporary folder and empty package caches
(PIP_CACHE_DIR and UV_CACHE_DIR point at new empty folders), so every wheel is downloaded:

- `pip`: what `make setup` did before the lock, `python -m venv .venv` then
  `.venv/bin/pip install -e '.[dev]'` (whatever is newest that day);
- `uv`:  what `make setup` does now, bootstrap uv from tools/uv-requirements.txt into .uv,
  then `uv sync --locked --extra dev` (exactly the versions in uv.lock).

The Debian packages are left out (both modes need the same ones). Prints a table with the wall
time of each mode and the ratio uv / pip; the modes alternate over --repeats.

    .venv/bin/python tools/bench_setup.py --repeats 1
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def _timed(cmds: list[list[str]], cwd: Path, env: dict[str, str]) -> float:
    t0 = time.perf_counter()
    for cmd in cmds:
        subprocess.run(cmd, cwd=cwd, env=env, check=True, stdout=subprocess.DEVNULL)
    return time.perf_counter() - t0


def run_mode(mode: str, python: str) -> float:
    """Wall seconds of one set-up of `mode` ('pip' or 'uv') from empty caches."""
    with tempfile.TemporaryDirectory(prefix=f"setup-{mode}-") as tmp:
        root = Path(tmp)
        checkout = root / "pipevision"
        subprocess.run(["git", "clone", "-q", str(REPO), str(checkout)], check=True)
        env = dict(os.environ, PIP_CACHE_DIR=str(root / "pip-cache"))
        env.update(UV_CACHE_DIR=str(root / "uv-cache"), UV_PYTHON_DOWNLOADS="never")
        env.pop("VIRTUAL_ENV", None)
        if mode == "pip":
            cmds = [
                [python, "-m", "venv", ".venv"],
                [".venv/bin/pip", "install", "-q", "-e", ".[dev]"],
            ]
        else:
            cmds = [
                [python, "-m", "venv", ".uv"],
                [".uv/bin/pip", "install", "-q", "--require-hashes", "-r",
                 "tools/uv-requirements.txt"],
                [".uv/bin/uv", "sync", "-q", "--locked", "--extra", "dev", "--python", python],
            ]  # fmt: skip
        return _timed(cmds, checkout, env)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=1, help="alternating runs per mode (1)")
    ap.add_argument("--python", default=shutil.which("python3") or sys.executable,
                    help="the interpreter both venvs use (python3 on PATH)")  # fmt: skip
    args = ap.parse_args(argv)
    times: dict[str, list[float]] = {"pip": [], "uv": []}
    for i in range(args.repeats):
        for mode in ("pip", "uv") if i % 2 == 0 else ("uv", "pip"):
            times[mode].append(run_mode(mode, args.python))
            print(f"  run {i + 1} {mode}: {times[mode][-1]:.1f} s", flush=True)
    pip, uv = min(times["pip"]), min(times["uv"])
    print("\n| set-up from empty caches | wall (min of runs) | ratio to pip |")
    print("|---|---|---|")
    print(f"| pip install -e '.[dev]' (unlocked) | {pip:.1f} s | 1.00 |")
    print(f"| uv bootstrap + uv sync --locked | {uv:.1f} s | {uv / pip:.2f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
