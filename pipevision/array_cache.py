"""Arrays that take a second to compute and come out the same on every run, kept on disk.

A camera's ray through every pixel (`camera.CameraModel.pixel_rays`: the distortion inverted
at each pixel by Newton's method, ~0.5 s per camera at half resolution) depends only on the
camera model and on the code that computes it, yet every command paid it at start: most of a
one-pair `pipevision detect`. `load_or_compute` keeps such arrays as .npy files in the user's
cache folder, named by a hash of the key and of the computing modules' source (an edit of
that code computes them again):

- the folder: $PIPEVISION_CACHE_DIR, else $XDG_CACHE_HOME/pipevision, else
  ~/.cache/pipevision; PIPEVISION_CACHE_DIR=off keeps nothing;
- a file is written whole (a temporary file renamed), so a reader never sees half of one;
- a file that cannot be read, or holds another shape or type than the array computed, is
  computed again and replaced; a folder that cannot be written costs only the time.
"""

from __future__ import annotations

import hashlib
import os
import tempfile
from collections.abc import Callable, Iterable
from functools import lru_cache
from pathlib import Path

import numpy as np


def cache_dir() -> Path | None:
    """The folder the arrays are kept in (module docstring), or None when turned off."""
    chosen = os.environ.get("PIPEVISION_CACHE_DIR", "")
    if chosen.strip().lower() == "off":
        return None
    if chosen:
        return Path(chosen)
    xdg = os.environ.get("XDG_CACHE_HOME", "")
    return (Path(xdg) if xdg else Path.home() / ".cache") / "pipevision"


@lru_cache(maxsize=16)
def _source_hash(sources: tuple[str, ...]) -> str:
    h = hashlib.sha256()
    for s in sources:
        h.update(Path(s).read_bytes())
    return h.hexdigest()


def load_or_compute(
    kind: str,
    key: bytes,
    sources: Iterable[str | Path],
    compute: Callable[[], np.ndarray],
    shape: tuple[int, ...],
    dtype: np.dtype | type,
) -> np.ndarray:
    """The array of `key`, from the cache when it holds it, else computed and kept.

    Args:
        kind: a name for the kind of array (the file's prefix), e.g. "rays".
        key: bytes that determine the array (e.g. a camera model's parameters).
        sources: the files of the code that computes it (their content is part of the name).
        compute: makes the array when the cache has none.
        shape: the shape `compute` returns; a file holding another is not used.
        dtype: the type `compute` returns, likewise.
    """
    folder = cache_dir()
    if folder is None:
        return compute()
    digest = hashlib.sha256(key + _source_hash(tuple(sorted(map(str, sources)))).encode())
    path = folder / f"{kind}-{digest.hexdigest()[:32]}.npy"
    try:
        arr = np.load(path, allow_pickle=False)
        if arr.shape == tuple(shape) and arr.dtype == np.dtype(dtype):
            return arr
    except (OSError, ValueError, EOFError):  # absent, unreadable, truncated, not an .npy
        pass
    arr = compute()
    _keep(path, arr)
    return arr


def _keep(path: Path, arr: np.ndarray) -> None:
    """Write `arr` at `path` whole, or not at all (an unwritable folder is not an error)."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=path.stem, suffix=".tmp", dir=path.parent)
    except OSError:
        return
    try:
        with os.fdopen(fd, "wb") as f:
            np.save(f, np.ascontiguousarray(arr), allow_pickle=False)
        os.replace(tmp, path)
    except OSError:
        Path(tmp).unlink(missing_ok=True)
