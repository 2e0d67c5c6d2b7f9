"""Arm poses for the system calibration: joint states per image, or a file of 4x4 poses.

Joint-state files (one row per image; angles in radians, in RobotModel.arm_joint_names order):

- CSV with a header row: ``image,q1,q2,...,q7`` (the joint columns may carry any names);
  `image` is the file name (or path) of the image taken at that joint state.
- YAML: a mapping ``image name: [q1, ..., q7]``.

Pose files (as robot_cali.txt of Tabb & Ahmad Yousef's data sets): optionally the count, then
16 numbers (a 4x4 row-major matrix) per image, aligned with the images in sorted order. The
convention flag says whether each matrix is the gripper pose in the base (T_base_gripper) or
its inverse (T_gripper_base, "base to gripper"); the unit flag scales the translations to metres.
"""

from __future__ import annotations

import csv
import os
from pathlib import Path

import numpy as np

from pipevision.errors import CalibrationError
from pipevision.transforms import check_T, invert_T
from pipevision.user_files import read_text_file, read_yaml_file

POSE_CONVENTIONS = ("T_base_gripper", "T_gripper_base")
UNITS = {"m": 1.0, "mm": 1e-3, "cm": 1e-2}
MAX_JOINT_RAD = 2 * np.pi  # a joint state beyond this is in degrees, no arm's radians


def load_joint_states(path: str | Path, n_joints: int = 7) -> dict[str, np.ndarray]:
    """Read per-image joint states (CSV or YAML) as {image file name: (n_joints,) [rad]}.

    A joint angle beyond 2 pi is refused (CalibrationError): degrees, not radians.
    """
    path = Path(path)
    rows: dict[str, list] = {}
    if path.suffix.lower() in (".yaml", ".yml"):
        doc = read_yaml_file(path, CalibrationError, "joint states file")
        if not isinstance(doc, dict):
            raise CalibrationError(f"{path}: expected a mapping 'image: [q1, ...]', got {doc!r}")
        rows = {str(k): v for k, v in doc.items()}
    else:
        text = read_text_file(path, CalibrationError, "joint states file")
        reader = csv.reader(line for line in text.splitlines() if line.strip())
        header = next(reader, None)
        if not header or header[0].strip().lower() != "image":
            raise CalibrationError(
                f"{path}: the first row must be a header starting with 'image' "
                f"(image,q1,...,q{n_joints}), got {header}"
            )
        for line_no, row in enumerate(reader, start=2):
            rows[row[0].strip()] = row[1:]
            if len(row) - 1 != n_joints:
                raise CalibrationError(
                    f"{path}:{line_no}: expected {n_joints} joint values, got {len(row) - 1}"
                )
    out = {}
    for name, q in rows.items():
        try:
            arr = np.asarray(q, dtype=float).reshape(-1)
        except (TypeError, ValueError) as err:
            raise CalibrationError(f"{path}: joint values of {name} are not numbers: {q}") from err
        if arr.shape != (n_joints,) or not np.all(np.isfinite(arr)):
            raise CalibrationError(
                f"{path}: {name} needs {n_joints} finite joint angles [rad], got {q}"
            )
        if np.max(np.abs(arr)) > MAX_JOINT_RAD:
            raise CalibrationError(
                f"{path}: joint angles must be radians; those of {name} reach "
                f"{np.max(np.abs(arr)):.3g} rad (beyond 2 pi): are they in degrees?"
            )
        out[os.path.basename(name)] = arr
    if not out:
        raise CalibrationError(f"{path} holds no joint states")
    return out


def match_joint_states(
    images: list[str], states: dict[str, np.ndarray], source: str
) -> list[np.ndarray]:
    """The joint state of each image (by file name), or an error naming those without one."""
    missing = [p for p in images if os.path.basename(p) not in states]
    if missing:
        raise CalibrationError(
            f"{source} has no joint state for {len(missing)} of {len(images)} images: "
            f"{', '.join(missing)}"
        )
    return [states[os.path.basename(p)] for p in images]


def load_pose_file(path: str | Path, convention: str, unit: str = "m") -> np.ndarray:
    """Read a file of 4x4 poses and return them as (N, 4, 4) T_base_gripper [m].

    Args:
        path: text file, whitespace-separated numbers: an optional count, then 16 per pose.
        convention: "T_base_gripper" (gripper pose in the base) or "T_gripper_base" (the
            inverse; robot_cali.txt of the Tabb data sets).
        unit: unit of the translations: "m", "cm" or "mm".
    """
    if convention not in POSE_CONVENTIONS:
        raise CalibrationError(
            f"pose convention must be one of {POSE_CONVENTIONS}, got {convention!r}"
        )
    if unit not in UNITS:
        raise CalibrationError(f"pose unit must be one of {sorted(UNITS)}, got {unit!r}")
    try:
        values = np.array(Path(path).read_text().split(), dtype=float)
    except OSError as err:
        raise CalibrationError(f"cannot read poses {path}: {err}") from err
    except ValueError as err:
        raise CalibrationError(f"{path}: poses must be whitespace-separated numbers") from err
    if values.size % 16 == 1 and values[0] == (values.size - 1) // 16:
        values = values[1:]
    if values.size == 0 or values.size % 16:
        raise CalibrationError(
            f"{path}: expected an optional count and 16 numbers per 4x4 pose, got {values.size} "
            "numbers"
        )
    Ts = values.reshape(-1, 4, 4).copy()
    Ts[:, :3, 3] *= UNITS[unit]
    out = []
    for i, T in enumerate(Ts):
        try:
            check_T(T, f"pose {i}", tol=1e-4)
        except ValueError as err:
            raise CalibrationError(f"{path}: {err}") from err
        # re-orthonormalise the rotation printed with 6 digits
        U, _, Vt = np.linalg.svd(T[:3, :3])
        T[:3, :3] = U @ Vt
        out.append(T if convention == "T_base_gripper" else invert_T(T))
    return np.stack(out)
