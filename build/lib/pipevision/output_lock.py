"""One writer per output folder: a lock held while a command writes it.

Two runs into the same `--out` interleave their rows and overwrite each other's manifest; the
second one must be refused at its start instead. `output_lock(folder, command)` creates
`folder/.pipevision.lock`, holds an exclusive `flock` on it for the whole run and writes into it
who holds it (command, pid, host, start). A second writer finds the flock taken and gets an
`OutputError` naming the holder. The kernel releases a flock when its process dies, however it
dies, so a lock left by a killed run is stale by construction: the next run takes it (and says
whose it was) without any clean-up. Local file systems only: flock over NFS is not reliable.
"""

from __future__ import annotations

import datetime
import fcntl
import json
import os
import socket
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from pipevision.errors import OutputError, PipevisionError

LOCK_NAME = ".pipevision.lock"


def lock_holder(folder: str | Path) -> dict[str, Any] | None:
    """What the lock file of `folder` says of its last holder (None: no lock file, unreadable)."""
    try:
        doc = json.loads((Path(folder) / LOCK_NAME).read_text())
    except (OSError, ValueError):
        return None
    return doc if isinstance(doc, dict) else None


def _describe(holder: dict[str, Any] | None) -> str:
    if not holder:
        return "another process"
    return (
        f"`pipevision {holder.get('command', '?')}` (pid {holder.get('pid', '?')} on "
        f"{holder.get('host', '?')}, since {holder.get('since_utc', '?')})"
    )


def discard_if_empty(folder: str | Path) -> None:
    """Remove `folder` when it holds nothing but a released lock file (a refused run's)."""
    folder = Path(folder)
    try:
        if {p.name for p in folder.iterdir()} <= {LOCK_NAME} and lock_holder(folder) is None:
            (folder / LOCK_NAME).unlink(missing_ok=True)
            folder.rmdir()
    except OSError:
        pass  # not empty after all, or not ours to remove: leave it


@contextmanager
def output_lock(
    folder: str | Path, command: str, discard_if_refused: bool = False
) -> Iterator[Path]:
    """Hold `folder` for `command` (e.g. "process-bag") while the body runs; yields the folder.

    The folder is created when missing (the caller has checked that it may be). A lock file
    left by a process that no longer runs is taken over, with a line on stderr.
    `discard_if_refused`: when the body raises a PipevisionError (the run was refused: a bad
    input) and the folder holds nothing else, it is removed (the caller made it for this run).

    Raises:
        OutputError: another live process holds the folder, or the lock file cannot be made.
    """
    folder = Path(folder)
    path = folder / LOCK_NAME
    try:
        folder.mkdir(parents=True, exist_ok=True)
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    except OSError as err:
        raise OutputError(f"{folder}: cannot create the output lock {path.name}: {err}") from err
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise OutputError(
                f"{folder} is being written by {_describe(lock_holder(folder))}; wait for it to "
                "end or choose another output folder (two runs into one folder mix their rows)"
            ) from None
        stale = lock_holder(folder)
        if stale and stale.get("pid") != os.getpid():
            print(f"{folder}: taking over the lock left by {_describe(stale)}, which no longer "
                  "runs", file=sys.stderr)  # fmt: skip
        mine = {
            "command": command,
            "pid": os.getpid(),
            "host": socket.gethostname(),
            "since_utc": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        }
        os.ftruncate(fd, 0)
        os.pwrite(fd, (json.dumps(mine) + "\n").encode(), 0)
        try:
            yield folder
        finally:
            os.ftruncate(fd, 0)  # released: an empty lock file names no holder
            fcntl.flock(fd, fcntl.LOCK_UN)
    except PipevisionError:
        if discard_if_refused:  # an open descriptor does not keep a file or folder from removal
            discard_if_empty(folder)
        raise
    finally:
        os.close(fd)
