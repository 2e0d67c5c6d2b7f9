"""The locked environment: uv.lock agrees with pyproject.toml, and .venv holds what it locks.

`make demo` and `make test` install .venv from uv.lock (`uv sync --locked`), so a fresh machine
gets the versions CI tested. These tests fail when the lock is stale (pyproject.toml edited
without `uv lock`), when the running environment differs from the lock (a package added by
hand, one missing, one at another version), and when `make upgrade`'s helpers misreport.
"""

from __future__ import annotations

import importlib.metadata as md
import os
import re
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest
from packaging.markers import Marker
from packaging.specifiers import SpecifierSet
from packaging.utils import canonicalize_name

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tools"))
import upgrade  # noqa: E402


def _uv() -> str:
    """The uv that `make` bootstraps (.uv/bin/uv), else one on PATH; required in CI."""
    local = REPO / ".uv" / "bin" / "uv"
    found = str(local) if local.exists() else shutil.which("uv")
    if found is None:
        if os.environ.get("CI", "").lower() == "true":
            pytest.fail("uv not found: `make test` bootstraps it into .uv/")
        pytest.skip("uv not installed (run `make setup`)")
    return found


def _run_uv(*args: str) -> subprocess.CompletedProcess[str]:
    env = dict(os.environ, UV_PYTHON_DOWNLOADS="never")
    return subprocess.run(
        [_uv(), *args], cwd=REPO, env=env, capture_output=True, text=True, timeout=300
    )


def test_lock_is_up_to_date_with_pyproject():
    done = _run_uv("lock", "--check", "--python", sys.executable)
    assert done.returncode == 0, f"uv.lock is stale; run `uv lock`:\n{done.stderr}"


def test_lock_cutoff_is_pyprojects():
    lock = tomllib.loads((REPO / "uv.lock").read_text())
    project = tomllib.loads((REPO / "pyproject.toml").read_text())
    assert lock["options"]["exclude-newer"] == project["tool"]["uv"]["exclude-newer"]
    requires = project["project"]["requires-python"]
    assert SpecifierSet(lock["requires-python"]) == SpecifierSet(requires)


def _locked_for_this_interpreter() -> dict[str, str]:
    """name -> version that the lock selects on this interpreter (dev extra, not the project)."""
    done = _run_uv(
        "export", "--frozen", "--extra", "dev", "--no-hashes", "--no-header", "--no-emit-project"
    )
    assert done.returncode == 0, done.stderr
    wanted: dict[str, str] = {}
    for line in done.stdout.splitlines():
        if not line or line.startswith((" ", "#")):
            continue
        spec, _, marker = line.partition(";")
        name, _, version = spec.strip().partition("==")
        if marker.strip() and not Marker(marker.strip()).evaluate():
            continue
        wanted[canonicalize_name(name)] = version
    return wanted


def test_installed_environment_equals_the_lock():
    """An independent check of `uv sync`: the distributions importlib sees are the lock's."""
    if sys.prefix == sys.base_prefix:
        pytest.skip("not running in a virtual environment")
    installed = {
        canonicalize_name(d.metadata["Name"]): d.version
        for d in md.distributions()
        if Path(str(d.locate_file(""))).resolve().is_relative_to(Path(sys.prefix).resolve())
    }
    installed.pop("pipevision", None)
    wanted = _locked_for_this_interpreter()
    assert len(wanted) > 50  # the export was read
    differ = {
        n: (installed.get(n, "missing"), wanted.get(n, "not locked"))
        for n in set(installed) | set(wanted)
        if installed.get(n) != wanted.get(n)
    }
    assert not differ, f"installed vs locked: {differ}; run `make setup`"


def test_locked_dev_tools():
    lock = upgrade.locked_versions((REPO / "uv.lock").read_text())
    for tool in ("ruff", "mypy", "pytest", "hypothesis"):
        assert re.fullmatch(r"\d+(\.\d+)+\S*", lock[tool]), (tool, lock.get(tool))


def test_upgrade_reports_what_moved():
    before = {"numpy": "2.4.5", "mypy": "2.4.1", "gone": "1.0"}
    after = {"numpy": "2.4.5", "mypy": "2.5.0", "new": "0.1"}
    assert upgrade.moved(before, after) == [
        ("gone", "1.0", "-"),
        ("mypy", "2.4.1", "2.5.0"),
        ("new", "-", "0.1"),
    ]


def test_upgrade_moves_only_the_cutoff():
    text = (REPO / "pyproject.toml").read_text()
    moved = upgrade.set_cutoff(text, "2030-01-01T00:00:00Z")
    assert 'exclude-newer = "2030-01-01T00:00:00Z"' in moved
    assert len(moved.splitlines()) == len(text.splitlines())
    assert [a for a, b in zip(text.splitlines(), moved.splitlines(), strict=True) if a != b] == [
        line for line in text.splitlines() if line.startswith("exclude-newer")
    ]
    with pytest.raises(SystemExit, match="exclude-newer"):
        upgrade.set_cutoff("[project]\nname = 'x'\n", "2030-01-01T00:00:00Z")


def test_locked_versions_splits_by_marker():
    lock = """
version = 1
[[package]]
name = "numpy"
version = "2.5.5"
[[package]]
name = "numpy"
version = "2.4.6"
[[package]]
name = "ruff"
version = "0.17.7"
"""
    assert upgrade.locked_versions(lock) == {"numpy": "2.4.6 / 2.5.5", "ruff": "0.17.7"}
