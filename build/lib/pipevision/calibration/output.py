"""All-or-nothing output folders: write into a staging folder, move into place on success.

The folder's `manifest.json` (`pipevision.provenance`) is written into the stage last, from
`calibration_manifest`: the hash of the calibration files written, the config and the inputs.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from collections.abc import Callable, Iterable, Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from pipevision.errors import CalibrationError
from pipevision.provenance import (
    CALIBRATION_FILES,
    calibration_record,
    make_record,
    write_manifest,
)

ManifestMaker = Callable[[Path], Mapping[str, Any]]  # staging folder -> provenance record


def calibration_manifest(
    kind: str,
    out: str | Path,
    config: object,
    inputs: Iterable[str | Path],
    **extra: Any,
) -> ManifestMaker:
    """The manifest of a calibration output folder, for `staged_folder(out, manifest=...)`.

    Args:
        kind: "calibrate-stereo" or "calibrate-system".
        out: the final output folder (recorded as the calibration's path).
        config: the run's settings (a dataclass).
        inputs: the files read (images, joint or pose files, an input calibration's files).
        extra: more to record (the board, the arm input, the input calibration's record).
    """
    inputs = [Path(p) for p in inputs]

    def make(stage: Path) -> Mapping[str, Any]:
        written = [n for n in CALIBRATION_FILES if (stage / n).is_file()]
        calibration = calibration_record(stage) if written else None
        if calibration is not None:
            calibration["path"] = str(Path(out).resolve())
        return make_record(kind, config, calibration, inputs, **extra)

    return make


@contextmanager
def staged_folder(out: str | Path, manifest: ManifestMaker | None = None) -> Iterator[Path]:
    """Yield an empty staging folder beside `out`; on success its files replace those in `out`.

    With `manifest`, its record of the staged files is written as `manifest.json` when the
    body has finished, before the move.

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
        if manifest is not None:
            write_manifest(stage, manifest(stage))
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
