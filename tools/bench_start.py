"""Start-up of the `pipevision` command (issue 29): what a one-shot command pays before it works.

Every row is a fresh process, timed from outside (wall, from start to exit), the median of
--repeats runs taken in turn (row 1, row 2, ..., row 1, ...: a drift of the machine's speed
spreads over all rows); each command runs once first, unmeasured, so that the numba kernel
caches and the bytecode caches are warm (a user's second run). Rows:

- `pipevision --help`, and `pipevision detect --calib calib/sim L.png R.png` on one rendered
  pair (full resolution; --pair reuses a folder of `pipevision render`), against the issue's
  targets (detect <= 1.0 s, --help <= 0.3 s);
- the same detect without bytecode caches (PYTHONDONTWRITEBYTECODE=1: every module compiled
  from source, as on a machine that sets it);
- detect's parts, in-process clocks of one fresh process: its imports, the pipeline's set-up
  (undistortion tables, the stereo ROI's maps, loading the cached kernels) and the detection;
- `python -c "import numpy, cv2"`, the floor any detect pays, and `python -c pass`;
- the numba floor: numpy and cv2 imported and one trivial cached kernel called (numba's import,
  its CPU target's set-up on the first kernel, which imports scipy.linalg through
  `numba.np.arraymath`'s BLAS check, and a cache load): what any process running a compiled
  kernel pays before pipevision's own code; the line under the table gives detect less it;
- each big import alone (`python -c "import X"`): what detect still imports (numpy, cv2,
  numba, scipy.linalg, which numba's linear algebra loads with the kernels, yaml) and what it
  no longer does (scipy.stats, scipy.spatial.transform, filterpy, pinocchio, rerun, open3d).

    .venv/bin/python tools/bench_start.py --repeats 5
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent
TARGETS_S = {"pipevision --help": 0.3, "pipevision detect (one pair)": 1.0}
STILL = ("numpy", "cv2", "numba", "scipy.linalg", "yaml")
AVOIDED = ("scipy.stats", "scipy.spatial.transform", "filterpy.kalman", "pinocchio", "rerun")
AVOIDED += ("open3d",)

NUMBA_ROW = "numpy, cv2 and one cached numba kernel (numba floor)"
TRIVIAL_KERNEL = """
from numba import njit


@njit(cache=True)
def total(x):
    s = 0.0
    for i in range(x.shape[0]):
        s += x[i]
    return s
"""
NUMBA_FLOOR = "import numpy, cv2, trivial; trivial.total(numpy.ones(3))"

# detect_files' three phases, timed inside one fresh process
PARTS = """
import json, sys, time
t0 = time.perf_counter()
from pipevision.cli import detect as _cli
from pipevision.runs import detect_files as d, overlay as _o
from pipevision.vision import detection_text as _t
from pipevision.calib_files import load_stereo
from pipevision.io.images import read_bgr
from pipevision.vision.frame import StereoFrame
from pipevision.vision.pipeline import Pipeline
t1 = time.perf_counter()
calib, left, right = sys.argv[1:4]
load_stereo(calib)
frame = StereoFrame(read_bgr(left), read_bgr(right), 0, source=left)
pipeline = Pipeline.from_calib(calib, robot=False)
t2 = time.perf_counter()
pipeline.process(frame)
t3 = time.perf_counter()
print(json.dumps({"imports": t1 - t0, "set-up": t2 - t1, "detection": t3 - t2}))
"""


def _env(pyc: Path, write: bool) -> dict[str, str]:
    """The environment of a run: bytecode read from (and written to, if `write`) `pyc` only.

    Without `write`, `pyc` stays empty: every module is compiled from its source on every run.
    """
    env = dict(os.environ, PYTHONPYCACHEPREFIX=str(pyc))
    if write:
        env.pop("PYTHONDONTWRITEBYTECODE", None)
    else:
        env["PYTHONDONTWRITEBYTECODE"] = "1"
    return env


def _wall(cmd: list[str], env: dict[str, str]) -> float:
    t0 = time.perf_counter()
    subprocess.run(cmd, cwd=REPO, env=env, check=True, capture_output=True)
    return time.perf_counter() - t0


def _parts(cmd: list[str], env: dict[str, str]) -> dict[str, float]:
    out = subprocess.run(cmd, cwd=REPO, env=env, check=True, capture_output=True, text=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def _pair(folder: Path | None, tmp: Path) -> Path:
    if folder is not None:
        return folder
    out = tmp / "pair"
    subprocess.run([str(BIN / "pipevision"), "render", "--out", str(out)], check=True,
                   capture_output=True)  # fmt: skip
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5, help="runs of each row (median)")
    ap.add_argument("--pair", type=Path, default=None, help="a `pipevision render` folder")
    ap.add_argument("--no-imports", action="store_true", help="skip the single-import rows")
    args = ap.parse_args(argv)
    py, pv = str(sys.executable), str(BIN / "pipevision")
    with tempfile.TemporaryDirectory(prefix="bench-start-") as tmp:
        pyc, pair = Path(tmp) / "pyc", _pair(args.pair, Path(tmp))
        files = [str(REPO / "calib" / "sim"), str(pair / "left.png"), str(pair / "right.png")]
        warm, cold = _env(pyc, write=True), _env(Path(tmp) / "no-pyc", write=False)
        kernel = Path(tmp) / "floor_kernel"
        kernel.mkdir()
        (kernel / "trivial.py").write_text(TRIVIAL_KERNEL)
        numba_floor = f"import sys; sys.path.insert(0, {str(kernel)!r}); " + NUMBA_FLOOR
        rows: dict[str, tuple[list[str], dict[str, str]]] = {
            "pipevision --help": ([pv, "--help"], warm),
            "pipevision detect (one pair)": ([pv, "detect", "--calib", *files], warm),
            "pipevision detect, no .pyc": ([pv, "detect", "--calib", *files], cold),
            'python -c "import numpy, cv2" (floor)': ([py, "-c", "import numpy, cv2"], warm),
            'python -c "pass"': ([py, "-c", "pass"], warm),
            NUMBA_ROW: ([py, "-c", numba_floor], warm),
        }
        if not args.no_imports:
            for name in STILL + AVOIDED:
                rows[f"import {name}"] = ([py, "-c", f"import {name}"], warm)
        for cmd, env in rows.values():  # warm-up: kernel and bytecode caches
            _wall(cmd, env)
        parts_cmd = [py, "-c", PARTS, *files]
        _parts(parts_cmd, warm)
        times: dict[str, list[float]] = {name: [] for name in rows}
        parts: dict[str, list[float]] = {"imports": [], "set-up": [], "detection": []}
        for _ in range(args.repeats):
            for name, (cmd, env) in rows.items():
                times[name].append(_wall(cmd, env))
            for k, v in _parts(parts_cmd, warm).items():
                parts[k].append(v)
    med = {k: statistics.median(v) for k, v in times.items()}
    floor = med['python -c "import numpy, cv2" (floor)']
    print(f"median of {args.repeats} fresh processes each, caches warm; [s]\n")
    print("| what | median | min | max | target | / target | / floor |")
    print("| --- | ---: | ---: | ---: | ---: | ---: | ---: |")
    for name, ts in times.items():
        target = TARGETS_S.get(name)
        t_cols = f"{target:.1f} | {med[name] / target:.1f}x" if target else " | "
        print(f"| {name} | {med[name]:.2f} | {min(ts):.2f} | {max(ts):.2f} | {t_cols} "
              f"| {med[name] / floor:.1f}x |")  # fmt: skip
        if name == "pipevision detect, no .pyc":
            for k, v in parts.items():
                print(f"| detect's {k} (in-process) | {statistics.median(v):.2f} | {min(v):.2f} "
                      f"| {max(v):.2f} | | | |")  # fmt: skip
    own = med["pipevision detect (one pair)"] - med[NUMBA_ROW]
    print(f"\npipevision's own share of detect (detect less the numba floor): {own:.2f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
