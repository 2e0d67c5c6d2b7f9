"""What process-bag checks before it starts: the output folder, and every bag it is given.

A bag that cannot be processed stops the run before any bag is started (its results would be
missing anyway), so the user fixes the input once instead of after a long run.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from pipevision.errors import BagFormatError, OutputError, UsageError
from pipevision.io.bags.source import BagSource
from pipevision.runs.bag_config import ProcessBagConfig
from pipevision.runs.bag_outputs import (
    BAG_FIELD,
    bag_name,
    bag_outputs,
    bag_record,
    calibration_of,
    check_resume,
    rerun_file,
)


def make_out_dir(out: Path) -> None:
    """Create the output folder; OutputError when it is a file or cannot be written."""
    if out.exists() and not out.is_dir():
        raise OutputError(f"--out {out} is a file, expected a folder; choose another --out")
    try:
        out.mkdir(parents=True, exist_ok=True)
        (out / ".pipevision-write-test").touch()
        (out / ".pipevision-write-test").unlink()
    except OSError as err:
        raise OutputError(f"--out {out}: cannot write there ({err}); choose another --out") from err


def check_rerun_target(bags: Sequence[str | Path], target: str | None) -> None:
    """Refuse a --rerun TARGET that cannot take these bags, before anything is written.

    FILE.rrd takes one bag; with several, the name holds {bag} (each bag's name: one file per
    bag). `web` serves a viewer for one bag; several bags go to a running viewer's URL.

    Raises:
        UsageError: a FILE.rrd without {bag}, or `web`, given with several bags.
        OutputError: a recording file cannot be written where it points.
    """
    if target is None:
        return
    from pipevision.runs.detect_files import check_rerun_file

    several = len(bags) > 1
    if several and target.endswith(".rrd") and BAG_FIELD not in target:
        raise UsageError(
            f"--rerun {target}: one recording file for {len(bags)} bags; put {BAG_FIELD} in "
            f"the name for one file per bag (it becomes the bag's name), e.g. --rerun "
            f"'{Path(target).parent / (BAG_FIELD + '.rrd')}'"
        )
    if several and target == "web":
        raise UsageError(
            f"--rerun web serves a viewer for one bag, not {len(bags)}; pass FILE.rrd with "
            f"{BAG_FIELD} in its name (one file per bag) or a running viewer's rerun+http:// URL"
        )
    for bag in bags:
        path = rerun_file(target, bag_name(bag))
        if path is not None:
            check_rerun_file(path)


def check_bags(bags: Sequence[str | Path], cfg: ProcessBagConfig) -> int:
    """Open every bag and check what it needs before any is processed; returns the pair count.

    Raises:
        BagFormatError: a bag cannot be read, holds no stereo pair, or has no camera_info and
            no --calib is given (one error naming every such bag).
        CalibrationError: --calib names no calibration.
        ProvenanceError: earlier results of a bag in the output were made otherwise (resume).
    """
    errors: list[BagFormatError] = []
    total = 0
    for bag in bags:
        out = bag_outputs(bag, cfg)
        try:
            with BagSource(bag, cfg.bag, topics=dict(cfg.topics)) as source:
                calibration = calibration_of(source, cfg)
                total += len(source)
        except BagFormatError as err:
            errors.append(err)
            continue
        if cfg.resume and out.earlier:
            record = bag_record(out, cfg, calibration)
            check_resume(cfg.out_dir, out.name, record, with_processor=False)
    if len(errors) == 1:
        raise errors[0]
    if errors:
        raise BagFormatError(
            f"{len(errors)} of {len(bags)} bags cannot be processed (none was started; leave "
            "them out or fix them):\n" + "\n".join(f"- {e}" for e in errors)
        )
    return total
