"""process-bag's provenance: one record per bag in `OUT/manifest.json`; resume only on a match.

The manifest of a process-bag folder is `{"manifest_version", "kind": "process-bag", "bags":
{<name>: record}}` (`pipevision.provenance.make_record`): the calibration's hash (of the --calib
files, or of the bag's camera_info), the ProcessBagConfig and the processor (factory and its
`config`, when it has one), and the bag's files with sizes and mtimes. A run into a folder that
already holds rows of a bag resumes them only when the bag's record matches; otherwise it stops
with a ProvenanceError that lists the changes and says how to start afresh.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from pipevision.errors import ProvenanceError
from pipevision.io.bags.source import BagSource
from pipevision.provenance import (
    MANIFEST_NAME,
    MANIFEST_VERSION,
    calibration_record,
    camera_info_record,
    locked_manifest,
    make_record,
    read_manifest,
    record_changes,
    to_jsonable,
    write_json_atomic,
)
from pipevision.runs.bag_config import ProcessBagConfig
from pipevision.runs.bag_outputs import BagOutputs, check_camera_infos
from pipevision.runs.processor_factory import factory_name
from pipevision.vision.processor import Processor

KIND = "process-bag"
# ProcessBagConfig fields that do not change what a row holds (the calibration's content is
# compared by its hash, not by the folder's name).
NOT_COMPARED = ("out_dir", "resume", "rerun", "save_overlays", "results_format", "calib")


def processor_info(factory: Callable[[Path], Processor], process: Processor) -> dict[str, Any]:
    """The processor part of a record: "module:function" of the factory, and its `cfg`.

    A `functools.partial` is named by its function (its settings show in the config).
    """
    return {"factory": factory_name(factory), "config": to_jsonable(process.cfg)}


def calibration_of(source: BagSource, cfg: ProcessBagConfig) -> dict[str, Any]:
    """The calibration record of a bag's run: the --calib files, else the bag's camera_info.

    Raises:
        BagFormatError: no --calib and the bag lacks camera_info on a side.
        CalibrationError: --calib names no calibration.
    """
    if cfg.calib is not None:
        return calibration_record(cfg.calib)
    check_camera_infos(source)
    return camera_info_record(
        source.camera_infos, {"left": source.topics.left_info, "right": source.topics.right_info}
    )


def bag_record(
    out: BagOutputs,
    cfg: ProcessBagConfig,
    calibration: Mapping[str, Any],
    processor: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """The provenance record of one bag's run (`processor`: `processor_info`, once it is built)."""
    config = {**to_jsonable(cfg), "processor": processor}
    return make_record(KIND, config, calibration, [out.bag])


def bag_entry(out_dir: str | Path, name: str) -> dict[str, Any] | None:
    """The record of bag `name` in `out_dir`'s manifest, or None."""
    doc = read_manifest(out_dir)
    entry = (doc or {}).get("bags", {}).get(name)
    return entry if isinstance(entry, dict) else None


def check_resume(
    out_dir: str | Path, name: str, record: Mapping[str, Any], with_processor: bool
) -> None:
    """Refuse to resume `name`'s earlier results when they were made otherwise.

    Args:
        out_dir: the output folder.
        name: the bag's output name.
        record: this run's record.
        with_processor: compare the processor part too (False before it is built).

    Raises:
        ProvenanceError: no record of the earlier results, or a record that differs.
    """
    old = bag_entry(out_dir, name)
    fix = (
        f"to start afresh (replacing the results of {name}) run again with --no-resume, "
        "or pass another --out"
    )
    if old is None:
        raise ProvenanceError(
            f"{Path(out_dir) / MANIFEST_NAME}: holds no record of how the results of {name} "
            f"were made (written by an older pipevision, or the manifest was removed), so they "
            f"cannot be resumed safely; {fix}"
        )
    ignore = NOT_COMPARED + (() if with_processor else ("processor",))
    changes = record_changes(old, record, ignore)
    if changes:
        raise ProvenanceError(
            f"{out_dir}: the results of {name} were made with other inputs: "
            + "; ".join(changes)
            + f". Resuming would mix them; {fix}"
        )


def save_entry(out_dir: str | Path, name: str, record: Mapping[str, Any]) -> None:
    """Put `name`'s record into `out_dir/manifest.json` (under a lock: workers share it)."""
    with locked_manifest(out_dir) as doc:
        doc = doc if doc and doc.get("kind") == KIND else None
        doc = doc or {"manifest_version": MANIFEST_VERSION, "kind": KIND, "bags": {}}
        doc["bags"][name] = dict(record)
        doc["written_by"] = record.get("written_by")
        write_json_atomic(Path(out_dir) / MANIFEST_NAME, doc)
