"""File-level calibration runs behind `pipevision calibrate`: globs in, result folders out.

Every output is written into a staging folder and moved into place only once all of it has
been written, so a failed run leaves no half-written calibration behind.
"""

from __future__ import annotations

import glob
import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pipevision.calib_files import (
    SYSTEM_EXTRINSICS_FILE,
    SystemExtrinsics,
    kalibr_cannot_hold,
    load_kalibr,
    load_stereo,
    save_kalibr,
    save_stereo,
    save_system_extrinsics,
)
from pipevision.calib_files.housing import HOUSING_FILE, save_housing
from pipevision.calibration.arm_poses import load_joint_states, load_pose_file, match_joint_states
from pipevision.calibration.corners import Board
from pipevision.calibration.flat_port import PortConfig, calibrate_flat_ports
from pipevision.calibration.flat_port_report import (
    flat_port_report,
    flat_port_summary,
    plot_flat_port_residuals,
)
from pipevision.calibration.intrinsics import CalibConfig
from pipevision.calibration.output import calibration_manifest, staged_folder
from pipevision.calibration.plausibility import (
    flat_port_doubts,
    refuse_implausible,
    stereo_doubts,
    system_doubts,
)
from pipevision.calibration.report import (
    plot_board_errors,
    plot_coverage,
    plot_per_view,
    stereo_report,
    stereo_summary,
    system_report,
    system_summary,
)
from pipevision.calibration.stereo_calib import StereoCalibration, calibrate_stereo_files
from pipevision.calibration.system_calib import (
    SystemCalibration,
    SystemConfig,
    calibrate_system_files,
)
from pipevision.camera import CameraModel
from pipevision.errors import CalibrationError, ConfigError, PipevisionError
from pipevision.json_types import plain_json
from pipevision.provenance import calibration_record
from pipevision.robot_protocol import RobotLike
from pipevision.transforms import check_T


def expand_glob(pattern: str, what: str) -> list[str]:
    """The sorted files a glob matches, or a CalibrationError saying none did.

    A pattern that names an existing file is that file, and a folder part that exists as
    written is taken literally: a folder named `run[1]` is not read as a character class.
    """
    if Path(pattern).is_file():
        return [pattern]
    folder, name = os.path.split(pattern)
    matches = set(glob.glob(pattern))
    if folder and Path(folder).is_dir():
        matches |= set(glob.glob(os.path.join(glob.escape(folder), name)))
    files = sorted(p for p in matches if Path(p).is_file())
    if not files:
        raise CalibrationError(
            f"no {what} images match {pattern!r}; check the path and quote the glob"
        )
    return files


def _write_json(path: Path, doc: dict) -> None:
    path.write_text(json.dumps(plain_json(doc), indent=1, allow_nan=False))  # NaN as null


def run_stereo(
    left_glob: str,
    right_glob: str,
    board: Board,
    out: str | Path,
    config: CalibConfig | None = None,
    progress: bool = True,
    housing: str | None = None,
    air_calib: str | Path | None = None,
    port: PortConfig | None = None,
    accept_implausible: bool = False,
) -> tuple[StereoCalibration, str]:
    """Calibrate a stereo rig from image globs and write the result folder.

    Writes left.yaml and right.yaml (ROS), camchain.yaml (Kalibr; only for plumb_bob with k3
    held at 0, which is all Kalibr's radtan model holds), report.json, per_view_error.png,
    coverage_left.png, coverage_right.png and manifest.json (`pipevision.provenance`).

    With housing="flat" (cameras behind flat ports) it also estimates the ports from the same
    corners (`flat_port.calibrate_flat_ports`, the lenses from the in-air calibration folder
    `air_calib`, or estimated with a warning when it is None; glass and water from `port`) and
    writes housing.yaml, per_view_error_flat_port.png and report.json's `flat_port` section;
    left.yaml/right.yaml are then the best in-water pinhole approximation.

    A result without physical sense (`calibration.plausibility`: a baseline beyond metres, a
    flat-port fit worse than the in-water pinhole or a port beyond 100 mm, NaN) raises
    `ImplausibleCalibration` and writes nothing, unless `accept_implausible` (then written,
    its doubts in the summary and in report.json's `implausible`).

    Returns:
        (the calibration, the one-screen summary).

    Raises:
        ImplausibleCalibration: see above.
    """
    if housing not in (None, "flat"):
        raise CalibrationError(f"housing must be 'flat' or None, got {housing!r}")
    config = config or CalibConfig()
    left = expand_glob(left_glob, "left")
    right = expand_glob(right_glob, "right")
    lenses = None if air_calib is None else load_stereo(air_calib)
    cal = calibrate_stereo_files(left, right, board, config, progress=progress)
    flat = None
    if housing == "flat":
        start_T = cal.rig.T_right_left if lenses is None else lenses.T_right_left
        flat = calibrate_flat_ports(
            cal.corners_left, cal.corners_right, board, cal.left.Ts_cam_board, start_T, lenses,
            cal.rig, port,
        )  # fmt: skip
    doubts = stereo_doubts(cal, board) + ([] if flat is None else flat_port_doubts(flat, cal))
    doubts = refuse_implausible(doubts, accept_implausible, "the stereo calibration")
    out = Path(out)
    files = ["left.yaml", "right.yaml"]
    stale: list[str] = []  # outputs of an earlier run into `out` that this one replaces by none
    manifest = calibration_manifest("calibrate-stereo", out, config, [*left, *right], board=board)
    with staged_folder(out, manifest) as stage:
        save_stereo(cal.rig, stage)
        doc = stereo_report(cal, board, config)
        why = kalibr_cannot_hold(cal.rig.left) or kalibr_cannot_hold(cal.rig.right)
        if not why:
            save_kalibr(cal.rig, stage / "camchain.yaml")
            files.append("camchain.yaml")
        else:
            doc["camchain_note"] = f"camchain.yaml not written: {why}"
            stale.append("camchain.yaml")
        plot_per_view(cal, stage / "per_view_error.png")
        plot_coverage(cal.corners_left, cal.rig.left.size, stage / "coverage_left.png", "left")
        plot_coverage(cal.corners_right, cal.rig.right.size, stage / "coverage_right.png", "right")
        files += ["report.json", "per_view_error.png", "coverage_left.png", "coverage_right.png"]
        if flat is not None:
            save_housing(flat.housing, stage / HOUSING_FILE)
            plot_flat_port_residuals(flat, cal, stage / "per_view_error_flat_port.png")
            files += [HOUSING_FILE, "per_view_error_flat_port.png"]
            doc["flat_port"] = flat_port_report(flat, cal)
        else:
            stale += [HOUSING_FILE, "per_view_error_flat_port.png"]
        doc["files"] = files
        doc["implausible"] = doubts
        _write_json(stage / "report.json", doc)
    for name in stale:
        (out / name).unlink(missing_ok=True)
    summary = stereo_summary(cal, board, [str(out / f) for f in files])
    if "camchain_note" in doc:
        summary += "\n" + doc["camchain_note"]
    if flat is not None:
        summary += "\n" + flat_port_summary(flat, cal)
    return cal, summary + "".join(f"\nWARNING (accepted): {d}" for d in doubts)


def load_camera(path: str | Path) -> CameraModel:
    """The left camera of a calibration folder (ROS pair) or a Kalibr camchain.yaml."""
    path = Path(path)
    rig = load_kalibr(path) if path.is_file() else load_stereo(path)
    return rig.left


def load_transform(path: str | Path) -> np.ndarray:
    """A (4, 4) transform [m] from a text file of 16 numbers (row-major)."""
    try:
        values = np.array(Path(path).read_text().replace(",", " ").split(), dtype=float)
    except (OSError, ValueError) as err:
        raise CalibrationError(f"cannot read a 4x4 transform from {path}: {err}") from err
    if values.size != 16:
        raise CalibrationError(f"{path}: expected 16 numbers (a 4x4 matrix), got {values.size}")
    try:
        return check_T(values.reshape(4, 4), str(path), tol=1e-4)
    except ValueError as err:
        raise CalibrationError(
            f"{err}: expected a rigid 4x4 transform (R orthonormal, last row 0 0 0 1) [m]"
        ) from err


@dataclass(frozen=True)
class ArmInput:
    """Where the arm poses of a system calibration come from (joints or a poses file)."""

    joints: str | None = None  # joints.csv / .yaml with per-image joint angles [rad]
    poses: str | None = None  # text file of 4x4 poses, aligned with the sorted images
    poses_convention: str = "T_base_gripper"  # or "T_gripper_base" (robot_cali.txt)
    poses_unit: str = "m"  # translations in "m", "cm" or "mm"
    link: str = "arm_link_7"  # the link holding the board (joints only)
    urdf: str | None = None  # robot model (default: the packaged one)


def _arm_poses(images: list[str], arm: ArmInput, robot: RobotLike | None) -> np.ndarray:
    if (arm.joints is None) == (arm.poses is None):
        raise ConfigError("give exactly one of --joints FILE and --poses FILE")
    if arm.poses is not None:
        return load_pose_file(arm.poses, arm.poses_convention, arm.poses_unit)
    assert arm.joints is not None and robot is not None
    states = match_joint_states(images, load_joint_states(arm.joints), arm.joints)
    try:
        return np.stack([robot.link_pose(q, arm.link, frame="base") for q in states])
    except PipevisionError as err:
        raise CalibrationError(f"{arm.joints}: {err}") from err


def run_system(
    images_glob: str,
    arm: ArmInput,
    board: Board,
    out: str | Path,
    config: SystemConfig | None = None,
    calib: str | None = None,
    board_transform: str | None = None,
    progress: bool = True,
    accept_implausible: bool = False,
) -> tuple[SystemCalibration, str]:
    """Calibrate the system extrinsics from an image glob and arm poses; write the folder.

    Writes report.json, board_error.png, manifest.json, and for the eye-to-hand arrangement
    system_extrinsics.yaml (T_base_cam, and T_vehicle_cam through the robot model's
    T_vehicle_base).

    A result without physical sense (a median board error beyond centimetres, a camera metres
    from its mount, NaN: joints in degrees, poses in the wrong unit, a board in centimetres)
    raises `ImplausibleCalibration` and writes nothing, unless `accept_implausible`.

    Returns:
        (the calibration, the one-screen summary).

    Raises:
        ImplausibleCalibration: see above.
    """
    config = config or SystemConfig()
    images = expand_glob(images_glob, "calibration")
    robot = None
    if arm.joints is not None or config.arrangement == "eye-to-hand":
        from pipevision.robot import RobotModel

        robot = RobotModel.load(arm.urdf)
    Ts = _arm_poses(images, arm, robot)
    camera = load_camera(calib) if calib else None
    W = load_transform(board_transform) if board_transform else None
    cal = calibrate_system_files(images, Ts, board, config, camera, W, progress=progress)
    doubts = system_doubts(cal, board, arm.poses_unit if arm.poses else "m")
    doubts = refuse_implausible(doubts, accept_implausible, "the system calibration")
    out = Path(out)
    files = []
    T_vehicle_cam = None
    inputs = [*images, *(p for p in (arm.joints, arm.poses, board_transform) if p)]
    used = calibration_record(calib) if calib else None
    manifest = calibration_manifest(
        "calibrate-system", out, config, inputs, board=board, arm=arm, input_calibration=used
    )
    with staged_folder(out, manifest) as stage:
        doc = system_report(cal, board)
        if config.arrangement == "eye-to-hand":
            assert robot is not None
            T_vehicle_cam = robot.T_vehicle_base @ cal.T_base_cam
            doc["T_vehicle_cam"] = T_vehicle_cam.tolist()
            save_system_extrinsics(
                SystemExtrinsics(T_vehicle_cam, cal.T_base_cam), stage / SYSTEM_EXTRINSICS_FILE
            )
            files.append(SYSTEM_EXTRINSICS_FILE)
        plot_board_errors(cal, stage / "board_error.png")
        files += ["report.json", "board_error.png"]
        doc["files"] = files
        doc["implausible"] = doubts
        _write_json(stage / "report.json", doc)
    summary = system_summary(cal, [str(out / f) for f in files], T_vehicle_cam)
    return cal, summary + "".join(f"\nWARNING (accepted): {d}" for d in doubts)
