"""Move the locked environment to the newest releases, and say what moved (`make upgrade`).

The lock (uv.lock) is resolved with a cut-off date, `[tool.uv] exclude-newer` in
pyproject.toml, so re-locking after an edit of pyproject.toml gives the same versions on any
machine and any day. Upgrading is the one step that moves that date: this script sets it to
now, moves uv itself (tools/uv-requirements.txt, hash-locked), re-resolves every package with
`uv lock --upgrade`, and prints a table of the versions that changed. `make upgrade` then
installs the new lock and runs every check; commit the three files when they pass.

Standard library only: it runs before anything is installed but uv.
"""

from __future__ import annotations

import argparse
import datetime as dt
import re
import subprocess
import sys
import tomllib
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
LOCK = REPO / "uv.lock"
PYPROJECT = REPO / "pyproject.toml"
UV_REQUIREMENTS = REPO / "tools" / "uv-requirements.txt"
_CUTOFF = re.compile(r'^(exclude-newer\s*=\s*)"[^"]*"', re.MULTILINE)


def locked_versions(lock_text: str) -> dict[str, str]:
    """Package name -> version(s) in a uv.lock text ("a / b" where markers split one)."""
    found: dict[str, list[str]] = {}
    for package in tomllib.loads(lock_text).get("package", []):
        found.setdefault(package["name"], []).append(str(package.get("version", "?")))
    return {name: " / ".join(sorted(versions)) for name, versions in found.items()}


def moved(before: dict[str, str], after: dict[str, str]) -> list[tuple[str, str, str]]:
    """(name, before, after) for each package whose version changed, came or went."""
    names = sorted(set(before) | set(after))
    return [
        (n, before.get(n, "-"), after.get(n, "-")) for n in names if before.get(n) != after.get(n)
    ]


def set_cutoff(pyproject_text: str, stamp: str) -> str:
    """pyproject.toml's text with `[tool.uv] exclude-newer` set to `stamp`."""
    if not _CUTOFF.search(pyproject_text):
        raise SystemExit("pyproject.toml has no [tool.uv] exclude-newer line to move")
    return _CUTOFF.sub(rf'\g<1>"{stamp}"', pyproject_text, count=1)


def _run(cmd: list[str], **kwargs) -> subprocess.CompletedProcess[str]:
    print("+", " ".join(cmd), flush=True)
    return subprocess.run(cmd, check=True, text=True, cwd=REPO, **kwargs)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--uv", default=str(REPO / ".uv" / "bin" / "uv"), help="the uv to run")
    ap.add_argument("--cutoff", help="the new cut-off (RFC 3339, UTC; default: now)")
    args = ap.parse_args(argv)
    stamp = args.cutoff or dt.datetime.now(dt.UTC).strftime("%Y-%m-%dT%H:%M:%SZ")

    before = locked_versions(LOCK.read_text())
    old_uv = _run([args.uv, "--version"], capture_output=True).stdout.strip()
    PYPROJECT.write_text(set_cutoff(PYPROJECT.read_text(), stamp))

    # uv first, so that the new lock is written by the uv that will read it.
    header = UV_REQUIREMENTS.read_text().splitlines()[0]
    compiled = _run(
        [
            args.uv,
            "pip",
            "compile",
            "-",
            "--generate-hashes",
            "--universal",
            "--no-header",
            "--quiet",
            "--exclude-newer",
            stamp,
        ],
        input="uv\n",
        capture_output=True,
    ).stdout
    UV_REQUIREMENTS.write_text(header + "\n" + compiled)
    uv_home = Path(args.uv).resolve().parents[1]
    _run(
        [
            str(uv_home / "bin" / "pip"),
            "install",
            "-q",
            "--disable-pip-version-check",
            "--require-hashes",
            "-r",
            str(UV_REQUIREMENTS),
        ]
    )
    new_uv = _run([args.uv, "--version"], capture_output=True).stdout.strip()

    _run([args.uv, "lock", "--upgrade"])
    changes = moved(before, locked_versions(LOCK.read_text()))

    print(f"\ncut-off date: {stamp}; uv: {old_uv} -> {new_uv}")
    if not changes:
        print("no locked package moved")
    else:
        width = max(len(n) for n, _, _ in changes)
        print(f"{len(changes)} locked packages moved:")
        print(f"  {'package':<{width}}  {'locked before':<22} now")
        for name, old, new in changes:
            print(f"  {name:<{width}}  {old:<22} {new}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
