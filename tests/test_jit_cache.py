"""The first-run notice of numba compilation (jit_cache.py): said when a cache is missing/stale."""

from __future__ import annotations

import os
from pathlib import Path

import pipevision.jit_cache as jit


def test_missing_then_current_then_stale_cache(tmp_path, monkeypatch, capsys):
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    monkeypatch.setattr(jit, "_SAID", set())
    source = tmp_path / "kern.py"
    source.write_text("x = 1\n")
    assert not jit.is_cached(source)
    assert jit.note_compiling([source], "test kernels")
    assert "compiling the test kernels" in capsys.readouterr().err
    assert not jit.note_compiling([source], "test kernels")  # once per process
    index = tmp_path / "__pycache__" / "kern.f-1.py311.nbi"
    index.parent.mkdir()
    index.write_bytes(b"")
    assert jit.is_cached(source)
    old = source.stat().st_mtime - 100
    os.utime(index, (old, old))
    assert not jit.is_cached(source)  # the module changed after its kernels were cached


def test_numba_cache_dir_is_searched(tmp_path, monkeypatch):
    source = tmp_path / "pkg" / "kern.py"
    source.parent.mkdir()
    source.write_text("x = 1\n")
    cache = tmp_path / "cache"
    (cache / "deep" / "pkg").mkdir(parents=True)
    (cache / "deep" / "pkg" / "kern.g-3.py312.nbi").write_bytes(b"")
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(cache))
    assert jit.is_cached(source)


def test_the_edge_kernels_are_cached_after_a_warm_up(monkeypatch, capsys):
    """No notice once the kernels are compiled: every source it watches gets a cache index."""
    from pipevision.vision.edges import profiles

    profiles.warm_up()
    monkeypatch.setattr(jit, "_SAID", set())
    assert all(jit.is_cached(Path(f)) for f in profiles.kernel_sources())
    profiles.warm_up()
    assert "compiling" not in capsys.readouterr().err


def test_every_edge_kernel_module_is_watched():
    """The compile notice watches every vision/edges module holding a kernel (rim.py was
    missed once), and `make numba-caches` drops stale caches of every kernel file."""
    from pipevision.vision.edges import profiles

    edges = Path(profiles.__file__).parent
    holding = {p.resolve() for p in edges.glob("*.py") if "njit(cache=True" in p.read_text()}
    watched = {Path(f).resolve() for f in profiles.kernel_sources()}
    assert holding <= watched, f"not in kernel_sources(): {sorted(map(str, holding - watched))}"
    makefile = (edges.parents[2] / "Makefile").read_text()
    assert "KERNELS := $(shell grep -rl --include='*.py' 'njit.cache=True' pipevision)" in makefile
