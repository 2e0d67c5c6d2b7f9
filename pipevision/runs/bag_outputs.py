"""The output files of one bag in a process-bag folder (`pipevision.runs.process_bag`).

Their names (`BagOutputs`, made once per bag), the calibration written from the bag's
camera_info, the pose bag rebuilt from the rows, and the removal of all of them for a fresh
start (--no-resume).
"""

from __future__ import annotations

import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pipevision.errors import BagFormatError
from pipevision.io.bags.pair_faults import row_fault
from pipevision.io.bags.source import BagSource
from pipevision.io.results import read_rows
from pipevision.runs.bag_config import ProcessBagConfig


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
