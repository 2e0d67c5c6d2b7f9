"""The top-level API: cheap to import, and every name resolves and is documented in docs/api.md.

The examples of docs/api.md (and every other doc) run as scripts in tests/test_doc_examples.py.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

import pipevision

REPO = Path(__file__).resolve().parents[1]
API_MD = REPO / "docs" / "api.md"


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
