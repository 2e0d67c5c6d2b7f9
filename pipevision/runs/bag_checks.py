"""What process-bag checks before it starts: the output folder, and every bag it is given.

A bag that cannot be processed stops the run before any bag is started (its results would be
missing anyway), so the user fixes the input once instead of after a long run.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from pipevision.errors import BagFormatError, OutputError
from pipevision.io.bags.source import BagSource
from pipevision.runs.bag_config import ProcessBagConfig
from pipevision.runs.bag_manifest import bag_record, calibration_of, check_resume
from pipevision.runs.bag_outputs import bag_outputs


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
