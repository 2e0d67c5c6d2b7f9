"""Hints added to argparse's messages, for the mistakes users make most."""

from __future__ import annotations

import os
from collections.abc import Sequence


def unrecognized_hint(argv: Sequence[str], extras: Sequence[str]) -> str | None:
    """A hint for "unrecognized arguments" that are files the shell expanded from a glob.

    `--left dir/left*.png` unquoted reaches us as `--left dir/left1.png dir/left2.png ...`:
    argparse gives the first file to `--left` and calls the others unrecognized. The hint
    names the option and the quoted glob rebuilt from the files.
    """
    if any(e.startswith("--") for e in extras):
        return None  # an option the command does not have (`--scale 0.5`): argparse says so
    pathlike = [e for e in extras if _pathlike(e)]
    if not pathlike or len(pathlike) < len(extras) / 2:
        return None
    hints = []
    for option, files in _groups(argv, set(pathlike)):
        hints.append(f"{option} '{_pattern(files)}'" if option else f"'{_pattern(files)}'")
    return (
        "they look like files the shell expanded from an unquoted glob; "
        f"quote the glob: {', '.join(hints)}"
    )


def _pathlike(arg: str) -> bool:
    return not arg.startswith("-") and (os.path.exists(arg) or "/" in arg or "." in arg)


def _groups(argv: Sequence[str], extra: set[str]) -> list[tuple[str | None, list[str]]]:
    """(the option before a run of file arguments, the run) for each run holding an extra."""
    groups: list[tuple[str | None, list[str]]] = []
    option: str | None = None
    run: list[str] = []
    for arg in [*argv, "--"]:
        if _pathlike(arg):
            run.append(arg)
            continue
        if run and extra.intersection(run):
            groups.append((option, run))
        run = []
        option = arg if arg.startswith("--") else None
    return groups


def _pattern(files: Sequence[str]) -> str:
    """A glob that matches the files: their common folder, name prefix and suffix."""
    folders = {os.path.dirname(f) for f in files}
    names = [os.path.basename(f) for f in files]
    prefix = os.path.commonprefix(names).rstrip("0123456789")  # img_01, img_02: img_*
    suffix = os.path.commonprefix([n[len(prefix) :][::-1] for n in names])[::-1]
    suffix = suffix.lstrip("0123456789")
    name = f"{prefix}*{suffix}" if len(names) > 1 else names[0]
    folder = folders.pop() if len(folders) == 1 else "*"
    return os.path.join(folder, name) if folder else name
