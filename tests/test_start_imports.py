"""A command imports what it uses (issue 29): `pipevision detect` and `--help` start cheaply.

Each command runs in a fresh interpreter that prints the modules it loaded; the heavy stacks a
command does not use must be absent (the timings are tools/bench_start.py's, not a test's).
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]

# never on detect's path: trackers (filterpy, scipy.stats), rotations and k-d trees
# (scipy.spatial), solvers (scipy.optimize, scipy.sparse), the renderer, the viewer, the arm
# model (without joint angles nothing is masked) and the cluster
NOT_FOR_DETECT = {
    "filterpy", "scipy.stats", "scipy.spatial", "scipy.spatial.transform", "scipy.optimize",
    "scipy.sparse", "open3d", "rerun", "pinocchio", "distributed", "dask",
}  # fmt: skip
NOT_FOR_HELP = NOT_FOR_DETECT | {"numpy", "scipy", "cv2", "numba", "yaml", "zmq", "rosbags"}


def _modules_after(argv: list[str]) -> tuple[int, set[str], str]:
    """(exit code, loaded modules, stdout) of `pipevision ARGV` in a fresh interpreter."""
    code = (
        "import sys\n"
        "from pipevision.cli.main import main\n"
        f"rc = main({argv!r})\n"
        "print('MODULES', sorted(sys.modules))\n"
        "sys.exit(rc)\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO, timeout=600
    )
    head, _, mods = out.stdout.rpartition("MODULES ")
    assert mods, out.stderr
    return out.returncode, set(eval(mods)), head  # noqa: S307 (our own printed list)


def test_detect_imports_none_of_the_stacks_it_does_not_use(cli_pair, tmp_path):
    """Every stage runs (gravity: the pipe frames; the overlay: its drawing), one process."""
    pair = cli_pair
    truth = json.loads((pair / "truth.json").read_text())
    g = ",".join(f"{x:.6f}" for x in truth["gravity_cam"])
    argv = ["detect", "--calib", str(pair / "calib"), str(pair / "left.png"),
            str(pair / "right.png"), f"--gravity={g}", "--json",
            "--save-overlay", str(tmp_path / "o.png")]  # fmt: skip
    rc, loaded, out = _modules_after(argv)
    assert rc == 0 and (tmp_path / "o.png").is_file()
    doc = json.loads(out)
    assert doc["detected"] and np.array(doc["T_cam_pipe"]).shape == (4, 4)
    assert not loaded & NOT_FOR_DETECT
    assert {"numpy", "cv2", "numba"} <= loaded  # what it does need (the check is of something)


def test_help_imports_no_numerical_stack():
    rc, loaded, out = _modules_after(["--help"])
    assert rc == 0 and out.startswith("usage: pipevision")
    assert not loaded & NOT_FOR_HELP
