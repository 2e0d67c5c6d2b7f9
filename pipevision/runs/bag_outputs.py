"""One bag's outputs in a process-bag folder (`pipevision.runs.process_bag`) and their provenance.

Their names (`BagOutputs`, made once per bag); what an earlier run left, resumed or removed by
the bag's record in `OUT/manifest.json` (`prepare_outputs`); the calibration written from the
bag's camera_info; the pose bag rebuilt from the rows.

The manifest of a process-bag folder is `{"manifest_version", "kind": "process-bag", "bags":
{<name>: record}}` (`pipevision.provenance.make_record`): the calibration's hash (of the --calib
files, or of the bag's camera_info), the ProcessBagConfig and the processor (factory and its
`config`, when it has one), and the bag's files with sizes and mtimes. A run into a folder that
already holds rows of a bag resumes them only when the bag's record matches; otherwise it stops
with a ProvenanceError that lists the changes and says how to start afresh (or with
--no-resume, the earlier outputs are removed first).
"""

from __future__ import annotations

import shutil
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pipevision.errors import BagFormatError, ProvenanceError
from pipevision.io.bags.pair_faults import row_fault
from pipevision.io.bags.source import BagSource
from pipevision.io.results import read_rows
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
from pipevision.runs.processor_factory import ProcessorFactory, build_processor, factory_name
from pipevision.vision.processor import Processor


def bag_name(bag: str | Path) -> str:
    """The output name of a bag: file stem (ROS 1) or folder name (ROS 2)."""
    p = Path(bag)
    return p.stem if p.suffix == ".bag" else p.name


BAG_FIELD = "{bag}"  # in --rerun FILE.rrd: replaced by each bag's name


def rerun_file(target: str | None, name: str) -> Path | None:
    """The recording file of bag `name` for `--rerun TARGET` (None: no file; web or a URL)."""
    if target is None or not target.endswith(".rrd"):
        return None
    return Path(target.replace(BAG_FIELD, name))


@dataclass(frozen=True)
class BagOutputs:
    """One bag and its output files in a process-bag folder (see `pipevision.runs.process_bag`)."""

    bag: Path  # the input bag (a ROS 1 .bag file or a ROS 2 folder)
    name: str  # its output name (`bag_name`)
    out_dir: Path  # the output folder
    rows: Path  # <name>.jsonl or .csv
    other_rows: Path  # the rows file of the other format (an earlier run's, if any)
    poses: Path  # <name>_poses.bag (ROS 1) or <name>_poses/ (ROS 2)
    summary: Path  # <name>.summary.json
    calib: Path  # <name>_calib/ (the bag's camera_info, without --calib)
    overlays: Path  # <name>.overlays/ (--save-overlays: <seq>.png, `overlay_file`)
    rrd: Path | None  # the recording (--rerun FILE.rrd, `rerun_file`); None without one
    earlier: bool  # an earlier run left results: a non-empty rows file (`has_earlier`)


def bag_outputs(bag: str | Path, cfg: ProcessBagConfig) -> BagOutputs:
    """The output files of one bag, named once, and whether an earlier run left results."""
    name, out = bag_name(bag), Path(cfg.out_dir)
    ros1 = Path(bag).suffix == ".bag"
    rows = out / f"{name}.{cfg.results_format}"
    other = "csv" if cfg.results_format == "jsonl" else "jsonl"
    return BagOutputs(
        bag=Path(bag),
        name=name,
        out_dir=out,
        rows=rows,
        other_rows=out / f"{name}.{other}",
        poses=out / (f"{name}_poses.bag" if ros1 else f"{name}_poses"),
        summary=out / f"{name}.summary.json",
        calib=out / f"{name}_calib",
        overlays=out / f"{name}.overlays",
        rrd=rerun_file(cfg.rerun, name),
        earlier=has_earlier(rows),
    )


def overlay_file(out: BagOutputs, seq: int) -> Path:
    """The --save-overlays image of pair `seq`: <name>.overlays/<seq, 6 digits>.png."""
    return out.overlays / f"{seq:06d}.png"


def write_calibration(source: BagSource, cfg: ProcessBagConfig, out: BagOutputs) -> Path:
    """The calibration folder: --calib, else the bag's camera_info written to OUT/<name>_calib."""
    if cfg.calib is not None:
        return Path(cfg.calib)
    return write_camera_infos(source, out.calib)


def check_camera_infos(source: BagSource) -> None:
    """BagFormatError unless the bag has a camera_info on both sides (else --calib is needed)."""
    infos = source.camera_infos
    if set(infos) != {"left", "right"}:
        t = source.topics
        raise BagFormatError(
            f"{source.path}: no camera_info for both cameras (found "
            f"{', '.join(sorted(infos)) or 'none'}; topics {t.left_info} / {t.right_info}) and "
            "no --calib; pass --calib DIR (left.yaml + right.yaml) or name the camera_info "
            "topics with --left-info / --right-info"
        )


def write_camera_infos(source: BagSource, folder: Path) -> Path:
    """Write the bag's first CameraInfo of each side as left.yaml and right.yaml in `folder`.

    Raises:
        BagFormatError: the bag lacks a camera_info on a side (then --calib is needed).
    """
    from pipevision.calib_files import save_ros_camera
    from pipevision.camera import CameraModel

    check_camera_infos(source)
    for side, info in source.camera_infos.items():
        cam = CameraModel(
            info["width"], info["height"], info["K"], info["D"], info["distortion_model"], side
        )
        save_ros_camera(folder / f"{side}.yaml", cam, info["R"], info["P"])
    return folder


def has_earlier(rows: Path) -> bool:
    """True when an earlier run left results of the bag: a non-empty rows file.

    (A rows file is only created after the run's manifest record was saved; a summary alone is
    what a run that failed before its first row leaves, and holds nothing to resume.)
    """
    return rows.is_file() and rows.stat().st_size > 0


def remove_outputs(out: BagOutputs) -> None:
    """Remove a bag's earlier outputs (--no-resume)."""
    outputs = (out.rows, out.other_rows, out.summary, out.rrd, out.poses, out.calib, out.overlays)
    for target in outputs:
        if target is None:
            continue
        if target.is_dir():
            shutil.rmtree(target)
        else:
            target.unlink(missing_ok=True)


def write_poses(
    out: BagOutputs, ros2: bool, frame_id: str, record: dict[str, Any]
) -> dict[str, Any]:
    """Rebuild the pose bag from every row of the results file (this run's and earlier)."""
    from pipevision.io.bags.writer import write_pose_bag

    rows = read_rows(out.rows) if out.rows.is_file() else []
    target = out.poses
    if target.is_dir():
        shutil.rmtree(target)
    elif target.exists():
        target.unlink()
    fmt = "mcap" if ros2 else "ros1"
    _, n_poses = write_pose_bag(target, rows, fmt, frame_id, provenance=record)
    faults = [f for r in rows if (f := row_fault(r)) is not None]
    return {
        "poses_bag": str(target),
        "detected": sum(1 for r in rows if r.get("detected")),
        "poses": n_poses,
        "faults": len(faults),
        "first_fault": next((r["diagnostics"]["reason"] for r in rows if row_fault(r)), None),
    }


def prepare_outputs(
    out: BagOutputs, probe: BagSource, factory: ProcessorFactory, cfg: ProcessBagConfig
) -> tuple[Path, Processor, dict[str, Any]]:
    """Check the provenance of earlier results, write the calibration, build the processor.

    Returns:
        (calibration folder, processor, this run's provenance record, saved in the manifest).

    Raises:
        ProvenanceError: earlier results of this bag were made with other inputs, or written
            in the other rows format (resume).
    """
    calibration = calibration_of(probe, cfg)
    if has_earlier(out.other_rows):  # rows in the other format: never two formats in a folder
        if cfg.resume:
            old, new = out.other_rows.suffix[1:], cfg.results_format
            raise ProvenanceError(
                f"{out.out_dir}: an earlier run of {out.name} wrote its rows as {old} "
                f"({out.other_rows.name}); pass --format {old} to resume it, or --no-resume to "
                f"start over as {new}"
            )
        remove_outputs(out)
    resume = cfg.resume and out.earlier
    if resume:  # before anything is written: calibration, config, inputs
        check_resume(cfg.out_dir, out.name, bag_record(out, cfg, calibration), False)
    elif out.earlier:
        remove_outputs(out)
    calib = write_calibration(probe, cfg, out)
    process = build_processor(factory, calib)  # fresh per bag: the trackers keep state
    record = bag_record(out, cfg, calibration, processor_info(factory, process))
    if resume:
        check_resume(cfg.out_dir, out.name, record, with_processor=True)
    save_entry(cfg.out_dir, out.name, record)
    return calib, process, record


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
