"""The built package works anywhere: a wheel and an sdist are built, the wheel is installed into a
fresh venv outside the checkout (the locked versions of its dependencies), and there, in an empty
folder, the README's Python example, `pipevision demo --help` and a render-then-detect run.

This is what a `pip install pipevision` on another machine (or a Dask worker) gets: the packaged
calibration and URDF must be inside the wheel, nothing may be found through the source tree.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import tarfile
import zipfile
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
UV = REPO / ".uv" / "bin" / "uv"
DATA = (
    "pipevision/data/maris_uvms.urdf",
    "pipevision/data/calib/sim/left.yaml",
    "pipevision/data/calib/sim/right.yaml",
    "pipevision/data/calib/sim/camchain.yaml",
    "pipevision/data/calib/sim_port/housing.yaml",
    "pipevision/data/calib/sim_port/air/left.yaml",
    "pipevision/py.typed",
)

pytestmark = pytest.mark.slow


def _run(cmd: list[str], cwd: Path, env: dict[str, str] | None = None, timeout: float = 600):
    done = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, env=env, timeout=timeout)
    assert done.returncode == 0, f"{cmd}: {done.stderr[-3000:]}"
    return done


@pytest.fixture(scope="module")
def installed(tmp_path_factory) -> tuple[Path, Path]:
    """(the fresh venv's bin folder, the dist folder) with the built wheel installed."""
    if not UV.is_file():
        if os.environ.get("CI") == "true":
            pytest.fail(f"{UV} is missing: `make setup` installs it")
        pytest.skip(f"{UV} is missing: run `make setup`")
    root = tmp_path_factory.mktemp("wheel")
    dist = root / "dist"
    _run([str(UV), "build", "--wheel", "--sdist", "--out-dir", str(dist)], REPO)
    reqs = root / "requirements.txt"
    export = [str(UV), "export", "--project", str(REPO), "--frozen", "--no-hashes"]
    reqs.write_text(_run([*export, "--no-emit-project", "--no-dev"], REPO).stdout)
    venv = root / "venv"
    _run([str(UV), "venv", "-q", str(venv), "--python", sys.executable], root)
    wheel = next(dist.glob("pipevision-*.whl"))
    pip = [str(UV), "pip", "install", "-q", "--python", str(venv / "bin" / "python")]
    _run([*pip, "-r", str(reqs), str(wheel)], root)
    return venv / "bin", dist


def test_the_wheel_and_the_sdist_hold_the_package_data(installed):
    _, dist = installed
    wheel_names = set(zipfile.ZipFile(next(dist.glob("*.whl"))).namelist())
    assert set(DATA) <= wheel_names
    assert not [n for n in wheel_names if "__pycache__" in n or n.endswith((".nbi", ".nbc"))]
    with tarfile.open(next(dist.glob("*.tar.gz"))) as sdist:
        sdist_names = {n.split("/", 1)[1] for n in sdist.getnames() if "/" in n}
    assert set(DATA) <= sdist_names


def test_installed_package_is_the_wheel_not_the_checkout(installed, tmp_path):
    bin_dir, _ = installed
    code = "import pipevision; print(pipevision.__file__); print(pipevision.SIM_CALIB)"
    out = _run([str(bin_dir / "python"), "-c", code], tmp_path).stdout.split()
    assert all(not p.startswith(str(REPO)) for p in out), out
    assert Path(out[1]).is_dir()


def test_readme_example_runs_from_an_empty_folder(installed, tmp_path):
    bin_dir, _ = installed
    readme = (REPO / "README.md").read_text()
    (block,) = re.findall(r"```python\n(.*?)```", readme, re.S)
    (tmp_path / "example.py").write_text(block)
    out = _run([str(bin_dir / "python"), "example.py"], tmp_path).stdout
    assert re.search(r"\[\[", out)  # the printed T_cam_pipe


def test_cli_renders_and_detects_from_an_empty_folder(installed, tmp_path):
    bin_dir, _ = installed
    cli = str(bin_dir / "pipevision")
    assert "usage: pipevision demo" in _run([cli, "demo", "--help"], tmp_path).stdout
    _run([cli, "render", "--seed", "2", "--out", "pair"], tmp_path)
    pair = tmp_path / "pair"
    detect = [cli, "detect", "--calib", str(pair / "calib"), "--json"]
    out = _run([*detect, str(pair / "left.png"), str(pair / "right.png")], tmp_path).stdout
    assert '"detected": true' in out
