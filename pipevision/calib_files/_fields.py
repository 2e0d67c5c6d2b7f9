"""Checked reading of calibration YAML: files, fields, number lists, rotations, transforms.

Shared by the ROS, Kalibr and system-extrinsics readers. Every function raises
CalibrationError naming the file and the field, whatever the document holds (any YAML value
where any other is expected): no other exception leaves these readers.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import yaml

from pipevision.camera import CameraModel
from pipevision.errors import CalibrationError
from pipevision.transforms import check_T
from pipevision.user_files import read_yaml_file

# |R^T R - I| allowed in a file's rotation: ROS tools often write only 5-6 significant digits.
# Rotations within it are snapped to the nearest rotation matrix.
ROT_TOL = 1e-4


def read_yaml(path: str | Path) -> dict[str, Any]:
    """The YAML mapping in a file (CalibrationError when missing, unreadable or not a map)."""
    path = Path(path)
    doc = read_yaml_file(
        path, CalibrationError, "calibration file", "pass the folder or file of a calibration"
    )
    if doc is None:
        raise CalibrationError(f"{path} is empty: write the camera's calibration into it")
    if not isinstance(doc, dict):
        raise CalibrationError(
            f"{path}: expected a YAML mapping of fields, got {type(doc).__name__}"
        )
    return doc


def write_yaml(path: str | Path, doc: dict[str, Any], header: str = "") -> None:
    """Write `doc` as block YAML (lists of numbers inline), after a comment `header`."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(header + yaml.safe_dump(doc, sort_keys=False, default_flow_style=None))


def require(doc: dict[str, Any], key: str, path: Path | str, what: str, prefix: str = "") -> Any:
    """doc[key], or CalibrationError naming `prefix + key` and `what` was expected."""
    if key not in doc:
        raise CalibrationError(f"{path}: missing field {prefix}{key}, expected {what}")
    return doc[key]


def mapping(value: Any, path: Path | str, field_name: str, what: str) -> dict[str, Any]:
    """`value` if it is a YAML mapping, else CalibrationError."""
    if not isinstance(value, dict):
        raise CalibrationError(
            f"{path}: {field_name} must be a mapping ({what}), got {short(value)}"
        )
    return value


def positive_int(value: Any, path: Path | str, field_name: str, what: str) -> int:
    """`value` if it is a positive integer (not a bool), else CalibrationError."""
    if not isinstance(value, int) or isinstance(value, bool) or value <= 0:
        raise CalibrationError(
            f"{path}: {field_name} must be a positive integer ({what}), got {short(value)}"
        )
    return value


def floats(value: Any, path: Path | str, field_name: str, n: int | None, what: str) -> np.ndarray:
    """A flat list of n finite numbers (PyYAML reads '1e-5' as a string: accept that too)."""
    if not isinstance(value, list | tuple):
        raise CalibrationError(
            f"{path}: {field_name} must be a list, expected {what}, got {short(value)}"
        )
    try:
        a = np.array([float(x) for x in value], dtype=float)
    except (TypeError, ValueError, OverflowError) as err:
        raise CalibrationError(f"{path}: {field_name} holds a non-number, expected {what}") from err
    if n is not None and a.size != n:
        raise CalibrationError(f"{path}: {field_name} has {a.size} values, expected {n} ({what})")
    if not np.all(np.isfinite(a)):
        raise CalibrationError(f"{path}: {field_name} has non-finite values {a.tolist()}")
    return a


def transform_rows(value: Any, path: Path | str, field_name: str) -> np.ndarray:
    """A rigid transform written as a 4x4 list of rows."""
    if (
        not isinstance(value, list)
        or len(value) != 4
        or not all(isinstance(r, list) and len(r) == 4 for r in value)
    ):
        raise CalibrationError(
            f"{path}: {field_name} must be a 4x4 list of rows, got {short(value)}"
        )
    flat = floats([x for r in value for x in r], path, field_name, 16, "4x4 rows")
    return check_transform(flat.reshape(4, 4), path, field_name)


def check_rotation(R: np.ndarray, path: Path | str, field_name: str) -> np.ndarray:
    """R if it is a rotation to ROT_TOL, snapped to the nearest rotation (SVD), else raise."""
    err = float(np.abs(R.T @ R - np.eye(3)).max())
    if not err <= ROT_TOL or not np.linalg.det(R) > 0:
        raise CalibrationError(
            f"{path}: {field_name} is not a rotation (max |R^T R - I| = {err:.2g}, "
            f"det = {np.linalg.det(R):.6g}); expected an orthonormal matrix with det +1"
        )
    if err < 1e-12:
        return R  # already orthonormal to round-off: keep the file's digits
    U, _, Vt = np.linalg.svd(R)
    return U @ Vt


def check_transform(T: Any, path: Path | str, field_name: str) -> np.ndarray:
    """T as a (4, 4) rigid transform, its rotation snapped (CalibrationError if it is none)."""
    try:
        T = check_T(T, field_name, tol=ROT_TOL).copy()
    except ValueError as err:
        raise CalibrationError(
            f"{path}: {field_name}: {err}; expected a 4x4 rigid transform"
        ) from err
    T[:3, :3] = check_rotation(T[:3, :3], path, field_name)
    T[3] = [0.0, 0.0, 0.0, 1.0]
    return T


def make_camera(path: Path | str, field_name: str, *args: Any) -> CameraModel:
    """CameraModel(*args), its errors prefixed with the file and field."""
    try:
        return CameraModel(*args)
    except CalibrationError as err:
        raise CalibrationError(f"{path}: {field_name}: {err}") from err


def short(value: Any, limit: int = 80) -> str:
    """repr(value), cut to `limit` characters (a mangled file can hold a huge value)."""
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."
