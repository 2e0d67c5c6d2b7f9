"""The top-level API: cheap to import, every name resolves, and docs/api.md's examples run."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

import pipevision

REPO = Path(__file__).resolve().parents[1]
API_MD = REPO / "docs" / "api.md"
BLOCKS = re.findall(r"```python\n(.*?)```", API_MD.read_text(), flags=re.S)


def test_import_pipevision_loads_no_heavy_dependency():
    heavy = ("cv2", "open3d", "numba", "rerun", "pinocchio", "zmq", "rosbags", "scipy")
    code = f"import sys, pipevision; print([m for m in {heavy!r} if m in sys.modules])"
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]"


def test_every_public_name_resolves_and_is_documented():
    text = API_MD.read_text()
    assert len(set(pipevision.__all__)) == len(pipevision.__all__)
    for name in pipevision.__all__:
        assert getattr(pipevision, name) is not None, name
        assert f"`{name}`" in text, f"{name} is not in docs/api.md"
    assert set(dir(pipevision)) >= set(pipevision.__all__)
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        _ = pipevision.nope  # type: ignore[attr-defined]


def _marks(block: str) -> list[pytest.MarkDecorator]:
    return [pytest.mark.slow] if block.startswith("# slow") else []


@pytest.mark.parametrize(
    "block",
    [pytest.param(b, marks=_marks(b), id=f"block{i}") for i, b in enumerate(BLOCKS)],
)
def test_api_doc_example_runs(block, tmp_path, monkeypatch):
    (tmp_path / "calib").symlink_to(REPO / "calib")
    (tmp_path / "out").mkdir()
    monkeypatch.chdir(tmp_path)
    exec(compile(block, f"docs/api.md block {BLOCKS.index(block)}", "exec"), {})
