"""All-or-nothing output folders: write into a staging folder, move into place on success."""

from __future__ import annotations

import os
import shutil
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from pipevision.errors import CalibrationError


@contextmanager
def staged_folder(out: str | Path) -> Iterator[Path]:
    """Yield an empty staging folder beside `out`; on success its files replace those in `out`.

    If the body raises, the staging folder is deleted and `out` is left as it was. The staging
    folder is on the same file system as `out`, so the final moves are renames: a new `out` is
    one rename, an existing one gets each file replaced (files of `out` not written are kept).

    Raises:
        CalibrationError: `out` exists and is not a folder, or its parent cannot be written.
    """
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise CalibrationError(f"output {out} exists and is not a folder; choose another --out")
    parent = out.resolve().parent
    try:
        parent.mkdir(parents=True, exist_ok=True)
        stage = Path(tempfile.mkdtemp(prefix=f".{out.name}.staging-", dir=parent))
        umask = os.umask(0)
        os.umask(umask)
        stage.chmod(0o777 & ~umask)  # mkdtemp makes it private; the result should not be
    except OSError as err:
        raise CalibrationError(f"cannot create the output folder beside {out}: {err}") from err
    try:
        yield stage
    except BaseException:
        shutil.rmtree(stage, ignore_errors=True)
        raise
    try:
        if not out.exists():
            os.rename(stage, out)
            return
        for item in sorted(stage.iterdir()):
            target = out / item.name
            if target.is_dir():
                shutil.rmtree(target)
            os.replace(item, target)
        stage.rmdir()
    except OSError as err:
        shutil.rmtree(stage, ignore_errors=True)
        raise CalibrationError(f"cannot move the results into {out}: {err}") from err
