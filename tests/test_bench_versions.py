"""tools/bench_versions.py: two versions stepped frame by frame in worker processes."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tools"))

import bench_versions  # noqa: E402


@pytest.mark.slow
def test_a_version_against_itself_gives_both_rows_and_ratios(capsys):
    """This tree against itself (a folder: no worktree): both workers answer every frame and
    the table has the per-mode rows with finite, positive times."""
    assert bench_versions.main(["--old", str(ROOT), "--n", "3", "--repeats", "1"]) == 0
    out = capsys.readouterr().out
    rows = {line.split()[0]: line.split()[1:] for line in out.splitlines() if line[:6] in
            ("detect", "track ")}  # fmt: skip
    assert set(rows) == {"detect", "track"}, out
    for old, new, ratio in rows.values():
        assert float(old) > 0 and float(new) > 0 and 0.2 < float(ratio) < 5.0, out


def test_a_worker_that_cannot_start_is_named(tmp_path):
    """Frames a worker cannot read: it ends before its first line, and the comparison says
    so instead of waiting for it."""
    (tmp_path / "frames.npz").write_bytes(b"")
    with pytest.raises(RuntimeError, match="ended before it was ready"):
        bench_versions.compare({"old": tmp_path, "new": tmp_path}, tmp_path / "frames.npz", 1)
