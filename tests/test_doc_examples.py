"""Every Python block of README.md and docs/*.md runs as a user runs it: saved as a script in a
folder outside the repository (no `calib/` beside it), run by the package's python.

A block that needs what a test machine lacks (a SLURM or Kubernetes cluster, a live pose stream,
the variables of the text around it) starts with `# sketch: <what it needs>`; it is compiled, and
every name it imports from pipevision must exist. A block starting with `# slow` runs in the slow
tests only.
"""

from __future__ import annotations

import ast
import importlib
import re
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
DOCS = [REPO / "README.md", *sorted((REPO / "docs").glob("*.md"))]


def _blocks() -> list[tuple[str, str]]:
    out = []
    for doc in DOCS:
        for i, block in enumerate(re.findall(r"```python\n(.*?)```", doc.read_text(), re.S)):
            out.append((f"{doc.relative_to(REPO)}#{i}", block))
    return out


BLOCKS = _blocks()
RUN = [(n, b) for n, b in BLOCKS if not b.startswith("# sketch")]
SKETCHES = [(n, b) for n, b in BLOCKS if b.startswith("# sketch")]


def _param(name: str, block: str) -> object:
    marks = [pytest.mark.slow] if block.startswith("# slow") else []
    return pytest.param(block, marks=marks, id=name)


def test_the_docs_have_examples_and_every_sketch_says_what_it_needs():
    assert len(RUN) >= 12
    for name, block in SKETCHES:
        assert re.match(r"# sketch: \S.{8,}", block), f"{name}: say what the sketch needs"


@pytest.mark.parametrize("block", [_param(n, b) for n, b in RUN])
def test_example_runs_as_a_script_outside_the_repository(block, tmp_path):
    script = tmp_path / "example.py"
    script.write_text(block)
    done = subprocess.run(
        [sys.executable, str(script)], cwd=tmp_path, capture_output=True, text=True, timeout=900
    )
    assert done.returncode == 0, done.stderr[-3000:]
    assert "Traceback" not in done.stderr


@pytest.mark.parametrize("block", [_param(n, b) for n, b in SKETCHES])
def test_sketch_compiles_and_its_pipevision_names_exist(block):
    tree = ast.parse(block)
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("pipevision"):
            module = importlib.import_module(node.module or "")
            for alias in node.names:
                assert hasattr(module, alias.name), f"{node.module} has no {alias.name}"


def test_no_doc_names_a_file_outside_the_repository():
    """docs/ stands alone: a user has the repository, not the team's design notes or data."""
    outside = re.compile(r"\.\./shared|DESIGN\.md|STYLE\.md|/work/|\.\./\.\./")
    found = [
        f"{doc.relative_to(REPO)}:{i}: {line.strip()}"
        for doc in DOCS
        for i, line in enumerate(doc.read_text().splitlines(), start=1)
        if outside.search(line)
    ]
    assert not found, "\n".join(found)
