"""Calibration files: ROS camera_calibration pairs, Kalibr camchain.yaml, system extrinsics.

A calibration folder holds `left.yaml` and `right.yaml` (ROS camera_calibration format, with
the rectification of `StereoRig.rectify(0)`), or only a Kalibr `camchain.yaml`. Every problem
with a file raises CalibrationError naming the file, the field and what was expected.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from pipevision.camera import CameraModel
from pipevision.errors import CalibrationError
from pipevision.stereo import Rectification, StereoRig
from pipevision.transforms import check_T, make_T

_ROS_N_COEFFS = {"plumb_bob": (4, 5), "rational_polynomial": (8,), "equidistant": (4,)}
# |R^T R - I| allowed in a file's rotation: ROS tools often write only 5-6 significant digits.
# Rotations within it are snapped to the nearest rotation matrix.
_ROT_TOL = 1e-4


def _read_yaml(path: str | Path) -> dict[str, Any]:
    path = Path(path)
    if not path.is_file():
        raise CalibrationError(f"{path}: file not found; pass the folder or file of a calibration")
    try:
        doc = yaml.safe_load(path.read_text())
    except yaml.YAMLError as err:
        raise CalibrationError(f"{path}: not valid YAML: {err}") from err
    if not isinstance(doc, dict):
        raise CalibrationError(
            f"{path}: expected a YAML mapping of fields, got {type(doc).__name__}"
        )
    return doc


def _write_yaml(path: str | Path, doc: dict[str, Any], header: str = "") -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(header + yaml.safe_dump(doc, sort_keys=False, default_flow_style=None))


def _field(doc: dict[str, Any], key: str, path: Path | str, what: str, prefix: str = "") -> Any:
    if key not in doc:
        raise CalibrationError(f"{path}: missing field {prefix}{key}, expected {what}")
    return doc[key]


def _floats(value: Any, path: Path | str, field: str, n: int | None, what: str) -> np.ndarray:
    """A flat list of n finite numbers (PyYAML reads '1e-5' as a string: accept that too)."""
    if not isinstance(value, list | tuple):
        raise CalibrationError(f"{path}: {field} must be a list, expected {what}, got {value!r}")
    try:
        a = np.array([float(x) for x in value], dtype=float)
    except (TypeError, ValueError) as err:
        raise CalibrationError(f"{path}: {field} holds a non-number, expected {what}") from err
    if n is not None and a.size != n:
        raise CalibrationError(f"{path}: {field} has {a.size} values, expected {n} ({what})")
    if not np.all(np.isfinite(a)):
        raise CalibrationError(f"{path}: {field} has non-finite values {a.tolist()}")
    return a


def _ros_matrix(
    doc: dict[str, Any], key: str, path: Path, rows: int, cols: int | None
) -> np.ndarray:
    """A ROS {rows, cols, data} matrix; cols=None accepts any column count (distortion)."""
    node = _field(doc, key, path, "a mapping with rows, cols and data")
    if not isinstance(node, dict):
        raise CalibrationError(f"{path}: {key} must be a mapping with rows, cols and data")
    r = _field(node, "rows", path, f"{rows}", f"{key}.")
    c = _field(node, "cols", path, f"{cols if cols is not None else 'n'}", f"{key}.")
    if r != rows or (cols is not None and c != cols):
        raise CalibrationError(
            f"{path}: {key} is {r}x{c}, expected {rows}x{cols if cols is not None else 'n'}"
        )
    n = rows * c if isinstance(c, int) else None
    data = _field(node, "data", path, f"{n} numbers", f"{key}.")
    return _floats(data, path, f"{key}.data", n, f"{rows}x{c} row-major").reshape(rows, -1)


def _transform_rows(value: Any, path: Path | str, field: str) -> np.ndarray:
    """A rigid transform written as a 4x4 list of rows."""
    if (
        not isinstance(value, list)
        or len(value) != 4
        or not all(isinstance(r, list) and len(r) == 4 for r in value)
    ):
        raise CalibrationError(f"{path}: {field} must be a 4x4 list of rows, got {value!r}")
    flat = _floats([x for r in value for x in r], path, field, 16, "4x4 rows")
    return _check_transform(flat.reshape(4, 4), path, field)


def _check_rotation(R: np.ndarray, path: Path | str, field: str) -> np.ndarray:
    """R if it is a rotation to _ROT_TOL, snapped to the nearest rotation (SVD), else raise."""
    err = float(np.abs(R.T @ R - np.eye(3)).max())
    if err > _ROT_TOL or np.linalg.det(R) < 0:
        raise CalibrationError(
            f"{path}: {field} is not a rotation (max |R^T R - I| = {err:.2g}, "
            f"det = {np.linalg.det(R):.6g}); expected an orthonormal matrix with det +1"
        )
    if err < 1e-12:
        return R  # already orthonormal to round-off: keep the file's digits
    U, _, Vt = np.linalg.svd(R)
    return U @ Vt


def _check_transform(T: Any, path: Path | str, field: str) -> np.ndarray:
    try:
        T = check_T(T, field, tol=_ROT_TOL).copy()
    except ValueError as err:
        raise CalibrationError(f"{path}: {field}: {err}; expected a 4x4 rigid transform") from err
    T[:3, :3] = _check_rotation(T[:3, :3], path, field)
    T[3] = [0.0, 0.0, 0.0, 1.0]
    return T


def _camera(path: Path | str, field: str, *args: Any) -> CameraModel:
    try:
        return CameraModel(*args)
    except CalibrationError as err:
        raise CalibrationError(f"{path}: {field}: {err}") from err


def _ros_dict(camera: CameraModel, R: np.ndarray, P: np.ndarray) -> dict[str, Any]:
    def mat(a: np.ndarray) -> dict[str, Any]:
        a = np.atleast_2d(a)
        return {"rows": a.shape[0], "cols": a.shape[1], "data": [float(x) for x in a.ravel()]}

    return {
        "image_width": camera.width,
        "image_height": camera.height,
        "camera_name": camera.name,
        "camera_matrix": mat(camera.K),
        "distortion_model": camera.distortion_model,
        "distortion_coefficients": mat(camera.D),
        "rectification_matrix": mat(R),
        "projection_matrix": mat(P),
    }


def save_ros_camera(path: str | Path, camera: CameraModel, R: np.ndarray, P: np.ndarray) -> None:
    """Write one camera in the ROS camera_calibration YAML format (R (3, 3), P (3, 4))."""
    _write_yaml(path, _ros_dict(camera, np.asarray(R, float), np.asarray(P, float)))


def load_ros_camera(path: str | Path) -> tuple[CameraModel, np.ndarray, np.ndarray]:
    """Read one ROS camera_calibration YAML file.

    Returns:
        (camera, R, P): the raw camera, the (3, 3) rectification rotation and the (3, 4)
        rectified projection matrix.
    """
    path = Path(path)
    doc = _read_yaml(path)
    size = []
    for key in ("image_width", "image_height"):
        v = _field(doc, key, path, "a positive integer [px]")
        if not isinstance(v, int) or isinstance(v, bool) or v <= 0:
            raise CalibrationError(f"{path}: {key} must be a positive integer [px], got {v!r}")
        size.append(v)
    name = str(doc.get("camera_name", path.stem))
    K = _ros_matrix(doc, "camera_matrix", path, 3, 3)
    model = doc.get("distortion_model", "plumb_bob")  # absent in old files: ROS assumes this
    if model not in _ROS_N_COEFFS:
        raise CalibrationError(
            f"{path}: distortion_model is {model!r}, expected one of {tuple(_ROS_N_COEFFS)}"
        )
    D = _ros_matrix(doc, "distortion_coefficients", path, 1, None).ravel()
    if D.size not in _ROS_N_COEFFS[model]:
        raise CalibrationError(
            f"{path}: distortion_coefficients.data has {D.size} values, expected "
            f"{' or '.join(map(str, _ROS_N_COEFFS[model]))} for {model}"
        )
    R = _check_rotation(
        _ros_matrix(doc, "rectification_matrix", path, 3, 3), path, "rectification_matrix"
    )
    P = _ros_matrix(doc, "projection_matrix", path, 3, 4)
    if not np.allclose(P[2], [0.0, 0.0, 1.0, 0.0]) or P[0, 0] <= 0 or P[1, 1] <= 0:
        raise CalibrationError(
            f"{path}: projection_matrix must be [[fx', 0, cx', Tx], [0, fy', cy', Ty], "
            f"[0, 0, 1, 0]] with fx', fy' > 0, got {P.tolist()}"
        )
    camera = _camera(path, "camera_matrix", size[0], size[1], K, D, model, name)
    return camera, R, P


_RosPair = tuple[CameraModel, CameraModel, np.ndarray, np.ndarray, np.ndarray, np.ndarray]


def _load_ros_pair(folder: Path) -> _RosPair:
    """left, right, R1, R2, P1, P2 of a folder's left.yaml and right.yaml, checked as a pair."""
    lp, rp = folder / "left.yaml", folder / "right.yaml"
    left, R1, P1 = load_ros_camera(lp)
    right, R2, P2 = load_ros_camera(rp)
    if left.size != right.size:
        raise CalibrationError(
            f"{lp} is for {left.width}x{left.height} images but {rp} for "
            f"{right.width}x{right.height}; image_width/image_height must match"
        )
    if np.any(P1[:2, 3] != 0):
        raise CalibrationError(
            f"{lp}: projection_matrix has Tx, Ty = {P1[0, 3]}, {P1[1, 3]}, expected 0 "
            "(the left camera of a ROS pair); are left.yaml and right.yaml swapped?"
        )
    if P2[0, 3] == 0 and P2[1, 3] == 0:
        raise CalibrationError(
            f"{rp}: projection_matrix has Tx = Ty = 0, expected Tx = -fx' * baseline: "
            "this file is not the right camera of a stereo pair"
        )
    same = [P1[0, 0], P1[1, 1], P1[1, 2]], [P2[0, 0], P2[1, 1], P2[1, 2]]
    if not np.allclose(same[0], same[1], rtol=1e-6, atol=1e-6):
        raise CalibrationError(
            f"{rp}: projection_matrix fx', fy', cy' = {same[1]} differ from {lp}'s {same[0]}; "
            "both files must come from one stereo rectification"
        )
    return left, right, R1, R2, P1, P2


def load_stereo(folder: str | Path) -> StereoRig:
    """Read a calibration folder: left.yaml + right.yaml (ROS), or else camchain.yaml (Kalibr).

    From a ROS pair the relative pose is recovered from the rectification:
    X_right = R2^T R1 X_left + R2^T (Tx / fx', Ty / fy', 0).
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise CalibrationError(f"{folder}: calibration folder not found")
    names = [n for n in ("left.yaml", "right.yaml") if (folder / n).is_file()]
    if not names and (folder / "camchain.yaml").is_file():
        return load_kalibr(folder / "camchain.yaml")
    if len(names) < 2:
        missing = sorted({"left.yaml", "right.yaml"} - set(names))
        raise CalibrationError(
            f"{folder}: missing {' and '.join(missing)}; expected left.yaml and right.yaml "
            "(ROS camera_calibration) or a Kalibr camchain.yaml"
        )
    left, right, R1, R2, P1, P2 = _load_ros_pair(folder)
    t = np.array([P2[0, 3] / P2[0, 0], P2[1, 3] / P2[1, 1], 0.0])
    T_right_left = make_T(R2.T @ R1, R2.T @ t)
    try:
        return StereoRig(left, right, T_right_left)
    except CalibrationError as err:
        raise CalibrationError(f"{folder}: {err}") from err


def load_stereo_rectification(folder: str | Path) -> Rectification:
    """The rectification stored in a ROS pair (its R and P as they are, Q as OpenCV's)."""
    left, right, R1, R2, P1, P2 = _load_ros_pair(Path(folder))
    try:
        return Rectification.from_projections(left, right, R1, R2, P1, P2)
    except CalibrationError as err:
        raise CalibrationError(f"{folder}: {err}") from err


def save_stereo(rig: StereoRig, folder: str | Path) -> None:
    """Write `left.yaml` and `right.yaml` (ROS format) with the rectification rig.rectify(0)."""
    rect = rig.rectify(0.0)
    folder = Path(folder)
    save_ros_camera(folder / "left.yaml", rig.left, rect.R1, rect.P1)
    save_ros_camera(folder / "right.yaml", rig.right, rect.R2, rect.P2)


_KALIBR_MODELS = {"plumb_bob": "radtan", "equidistant": "equidistant"}
_TOPICS = ("/stereo/left/image_raw", "/stereo/right/image_raw")


def kalibr_cannot_hold(cam: CameraModel) -> str:
    """Why a camera cannot be written to a Kalibr camchain.yaml ("" when it can)."""
    if cam.distortion_model not in _KALIBR_MODELS:
        return (
            f"camera {cam.name!r} uses {cam.distortion_model}, which Kalibr cannot hold "
            "(pinhole radtan or equidistant only)"
        )
    if cam.distortion_model == "plumb_bob" and cam.D[4] != 0:
        return f"camera {cam.name!r} has k3 = {cam.D[4]}, but Kalibr radtan has only k1 k2 p1 p2"
    return ""


def save_kalibr(rig: StereoRig, path: str | Path) -> None:
    """Write a Kalibr camchain.yaml (pinhole cam0 = left, cam1 = right, T_cn_cnm1 = T_right_left).

    Kalibr radtan has 4 coefficients (k1 k2 p1 p2) and no rational model: a plumb_bob camera
    with k3 != 0 or a rational_polynomial camera raises CalibrationError.
    """
    doc: dict[str, Any] = {}
    for i, (cam, topic) in enumerate(zip((rig.left, rig.right), _TOPICS, strict=True)):
        why = kalibr_cannot_hold(cam)
        if why:
            raise CalibrationError(f"{path}: {why}; write the ROS pair with save_stereo instead")
        node: dict[str, Any] = {}
        if i == 1:
            node["T_cn_cnm1"] = [[float(x) for x in row] for row in rig.T_right_left]
        node["camera_model"] = "pinhole"
        node["intrinsics"] = [cam.fx, cam.fy, cam.cx, cam.cy]
        node["distortion_model"] = _KALIBR_MODELS[cam.distortion_model]
        node["distortion_coeffs"] = [float(x) for x in cam.D[:4]]
        node["resolution"] = [cam.width, cam.height]
        node["cam_overlaps"] = [1 - i]
        node["rostopic"] = topic
        doc[f"cam{i}"] = node
    _write_yaml(path, doc)


def load_kalibr(path: str | Path) -> StereoRig:
    """Read cam0 (left) and cam1 (right) of a Kalibr camchain.yaml (pinhole, radtan/equidistant)."""
    path = Path(path)
    doc = _read_yaml(path)
    cams = []
    for i, name in enumerate(("left", "right")):
        node = _field(doc, f"cam{i}", path, "a camera mapping (Kalibr camchain with 2 cameras)")
        if not isinstance(node, dict):
            raise CalibrationError(f"{path}: cam{i} must be a mapping, got {node!r}")
        p = f"cam{i}."
        model = _field(node, "camera_model", path, "pinhole", p)
        if model != "pinhole":
            raise CalibrationError(
                f"{path}: cam{i}.camera_model is {model!r}, expected 'pinhole' (omni, eucm and "
                "ds cameras are not supported)"
            )
        intrinsics = _field(node, "intrinsics", path, "[fu, fv, pu, pv]", p)
        fu, fv, pu, pv = _floats(intrinsics, path, f"cam{i}.intrinsics", 4, "fu, fv, pu, pv")
        dist = _field(node, "distortion_model", path, "radtan or equidistant", p)
        if dist not in ("radtan", "equidistant", "none"):
            raise CalibrationError(
                f"{path}: cam{i}.distortion_model is {dist!r}, expected radtan or equidistant"
            )
        if dist == "none":
            D = np.zeros(5)
        else:
            coeffs = _field(node, "distortion_coeffs", path, "4 numbers", p)
            D = _floats(coeffs, path, f"cam{i}.distortion_coeffs", 4, f"4 coefficients for {dist}")
        res = _field(node, "resolution", path, "[width, height]", p)
        w, h = _floats(res, path, f"cam{i}.resolution", 2, "width, height [px]")
        if w != round(w) or h != round(h) or w <= 0 or h <= 0:
            raise CalibrationError(
                f"{path}: cam{i}.resolution must be positive integers, got {res}"
            )
        model_name = "equidistant" if dist == "equidistant" else "plumb_bob"
        K = np.array([[fu, 0.0, pu], [0.0, fv, pv], [0.0, 0.0, 1.0]])
        cams.append(_camera(path, f"cam{i}", int(w), int(h), K, D, model_name, name))
    T = _field(doc["cam1"], "T_cn_cnm1", path, "a 4x4 transform (cam0 to cam1)", "cam1.")
    T_right_left = _transform_rows(T, path, "cam1.T_cn_cnm1")
    try:
        return StereoRig(cams[0], cams[1], T_right_left)
    except CalibrationError as err:
        raise CalibrationError(f"{path}: {err}") from err


@dataclass(frozen=True)
class SystemExtrinsics:
    """Where the left camera sits on the vehicle and relative to the arm base."""

    T_vehicle_cam: np.ndarray  # (4, 4) maps `cam` points into the vehicle frame
    T_base_cam: np.ndarray  # (4, 4) maps `cam` points into the arm base frame

    def __post_init__(self) -> None:
        for name in ("T_vehicle_cam", "T_base_cam"):
            T = _check_transform(getattr(self, name), "SystemExtrinsics", name).copy()
            T.setflags(write=False)
            object.__setattr__(self, name, T)


_SYSTEM_HEADER = """\
# pipevision system extrinsics.
# T_a_b is the pose of frame b in frame a: it maps b coordinates into a (4x4, metres).
# cam: LEFT camera optical frame, physical and unrectified (x right, y down, z forward).
# vehicle: vehicle body frame; base: arm base frame.
"""


def save_system_extrinsics(ext: SystemExtrinsics, path: str | Path) -> None:
    """Write the system extrinsics YAML (T_vehicle_cam, T_base_cam as 4x4 lists)."""
    doc = {
        name: [[float(x) for x in row] for row in getattr(ext, name)]
        for name in ("T_vehicle_cam", "T_base_cam")
    }
    _write_yaml(path, doc, _SYSTEM_HEADER)


def load_system_extrinsics(path: str | Path) -> SystemExtrinsics:
    """Read the system extrinsics YAML written by save_system_extrinsics."""
    path = Path(path)
    doc = _read_yaml(path)
    Ts = {
        name: _transform_rows(_field(doc, name, path, "a 4x4 list of rows"), path, name)
        for name in ("T_vehicle_cam", "T_base_cam")
    }
    return SystemExtrinsics(**Ts)


SYSTEM_EXTRINSICS_FILE = "system_extrinsics.yaml"  # its name in a calibration folder


def find_system_extrinsics(folder: str | Path) -> SystemExtrinsics | None:
    """The system extrinsics saved in a calibration folder, or None when it has none."""
    path = Path(folder) / SYSTEM_EXTRINSICS_FILE
    return load_system_extrinsics(path) if path.is_file() else None
