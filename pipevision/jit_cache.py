"""Whether numba's on-disk cache holds a module's compiled kernels, to say so before compiling.

numba compiles a `cache=True` kernel on its first call and keeps it in `__pycache__` beside the
module (or under NUMBA_CACHE_DIR); a first run compiles everything, 20-90 s of silence. The
callers that load kernels ask `note_compiling` first, and the user is told once what is happening.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Iterable
from pathlib import Path

_SAID: set[str] = set()


def _cache_dirs(source: Path) -> list[Path]:
    dirs = [source.parent / "__pycache__"]
    root = os.environ.get("NUMBA_CACHE_DIR")
    if root:
        dirs.append(Path(root))
    return dirs


def is_cached(source: Path) -> bool:
    """True when a numba cache index of `source`'s kernels exists and is newer than it."""
    try:
        mtime = source.stat().st_mtime
    except OSError:
        return True  # nothing to compile from
    for folder in _cache_dirs(source):
        pattern = f"{source.stem}.*.nbi"
        found = folder.glob(pattern) if folder.name == "__pycache__" else folder.rglob(pattern)
        if any(index.stat().st_mtime >= mtime for index in found):
            return True
    return False


def note_compiling(sources: Iterable[str | Path], what: str) -> bool:
    """Say on stderr, once per process, that `what` is being compiled when any is uncached.

    Returns:
        True when the message was printed (some source has no current cache).
    """
    cold = [Path(s) for s in sources if not is_cached(Path(s))]
    if not cold or what in _SAID:
        return False
    _SAID.add(what)
    print(
        f"pipevision: compiling the {what} (first run only: about a minute; later runs load "
        "them from the cache)",
        file=sys.stderr,
        flush=True,
    )
    return True
