"""ROS camera_calibration files: one camera per YAML, a stereo pair as left.yaml + right.yaml.

A calibration folder holds `left.yaml` and `right.yaml` (with the rectification of
`StereoRig.rectify(0)`), or only a Kalibr `camchain.yaml` (`kalibr.py`), which `load_stereo`
falls back to. Every problem with a file raises CalibrationError naming the file, the field and
what was expected.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from pipevision.calib_files._fields import (
    check_rotation,
    floats,
    make_camera,
    mapping,
    positive_int,
    read_yaml,
    require,
    short,
    write_yaml,
)
from pipevision.calib_files.kalibr import load_kalibr
from pipevision.camera import CameraModel
from pipevision.errors import ArgumentError, CalibrationError, OutputError
from pipevision.stereo import MAX_BASELINE_M, Rectification, StereoRig, swapped_cameras
from pipevision.transforms import make_T
from pipevision.user_files import kernel_filesystem, path_problem

_ROS_N_COEFFS = {"plumb_bob": (4, 5), "rational_polynomial": (8,), "equidistant": (4,)}


def _ros_matrix(
    doc: dict[str, Any], key: str, path: Path, rows: int, cols: int | None
) -> np.ndarray:
    """A ROS {rows, cols, data} matrix; cols=None accepts any column count (distortion)."""
    what = "a mapping with rows, cols and data"
    node = mapping(require(doc, key, path, what), path, key, what)
    shape = f"{rows}x{cols if cols is not None else 'n'}"
    r = require(node, "rows", path, f"{rows}", f"{key}.")
    c = require(node, "cols", path, f"{cols if cols is not None else 'n'}", f"{key}.")
    if (
        not all(isinstance(x, int) and not isinstance(x, bool) for x in (r, c))
        or r != rows
        or (cols is not None and c != cols)
        or c < 0
    ):
        raise CalibrationError(
            f"{path}: {key} is {short(r)}x{short(c)}, expected {shape} (rows x cols)"
        )
    data = require(node, "data", path, f"{rows * c} numbers", f"{key}.")
    return floats(data, path, f"{key}.data", rows * c, f"{rows}x{c} row-major").reshape(rows, c)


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
    write_yaml(path, _ros_dict(camera, np.asarray(R, float), np.asarray(P, float)))


def load_ros_camera(path: str | Path) -> tuple[CameraModel, np.ndarray, np.ndarray]:
    """Read one ROS camera_calibration YAML file.

    Returns:
        (camera, R, P): the raw camera, the (3, 3) rectification rotation and the (3, 4)
        rectified projection matrix.
    """
    path = Path(path)
    doc = read_yaml(path)
    size = [
        positive_int(require(doc, key, path, "a positive integer [px]"), path, key, "[px]")
        for key in ("image_width", "image_height")
    ]
    name = doc.get("camera_name", path.stem)
    name = name if isinstance(name, str) else str(name)[:80]
    K = _ros_matrix(doc, "camera_matrix", path, 3, 3)
    model = doc.get("distortion_model", "plumb_bob")  # absent in old files: ROS assumes this
    if not isinstance(model, str) or model not in _ROS_N_COEFFS:
        raise CalibrationError(
            f"{path}: distortion_model is {str(model)[:80]!r}, expected one of "
            f"{tuple(_ROS_N_COEFFS)}"
        )
    D = _ros_matrix(doc, "distortion_coefficients", path, 1, None).ravel()
    if D.size not in _ROS_N_COEFFS[model]:
        raise CalibrationError(
            f"{path}: distortion_coefficients.data has {D.size} values, expected "
            f"{' or '.join(map(str, _ROS_N_COEFFS[model]))} for {model}"
        )
    R = check_rotation(
        _ros_matrix(doc, "rectification_matrix", path, 3, 3), path, "rectification_matrix"
    )
    P = _ros_matrix(doc, "projection_matrix", path, 3, 4)
    if not np.allclose(P[2], [0.0, 0.0, 1.0, 0.0]) or P[0, 0] <= 0 or P[1, 1] <= 0:
        raise CalibrationError(
            f"{path}: projection_matrix must be [[fx', 0, cx', Tx], [0, fy', cy', Ty], "
            f"[0, 0, 1, 0]] with fx', fy' > 0, got {P.tolist()}"
        )
    cam = make_camera(path, "camera_matrix", size[0], size[1], K, D, model, name)
    return cam, R, P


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

    Raises:
        CalibrationError: the folder is missing or unusable, or its rig is no stereo rig's: the
            right camera left of the left one (the files swapped) or a baseline > 5 m (Tx in
            millimetres).
    """
    if not isinstance(folder, (str, Path)):
        raise ArgumentError(
            f"load_stereo takes a calibration folder (str or Path), got {type(folder).__name__}"
        )
    if not str(folder).strip():
        raise CalibrationError(
            f"calibration folder {str(folder)!r} is an empty path: pass the folder holding "
            "left.yaml and right.yaml, or a Kalibr camchain.yaml"
        )
    rig = _read_stereo(Path(folder))
    left_by = swapped_cameras(rig)
    if left_by:
        raise CalibrationError(
            f"{folder}: the right camera is {left_by:.4g} m to the left of the left camera "
            "(right.yaml's projection Tx > 0, or camchain's T_cn_cnm1 x > 0): are left and "
            "right swapped (the files, or --left/--right when calibrating)? recalibrate"
        )
    if rig.baseline > MAX_BASELINE_M:
        raise CalibrationError(
            f"{folder}: baseline {rig.baseline:.4g} m is beyond any stereo rig's "
            f"(> {MAX_BASELINE_M:g} m): is projection_matrix Tx (-fx' * baseline) in millimetres? "
            "it must be in metres"
        )
    return rig


def _read_stereo(folder: Path) -> StereoRig:
    if folder.is_file() and folder.suffix.lower() in (".yaml", ".yml"):
        return load_kalibr(folder)  # a camchain.yaml named directly
    if not folder.is_dir():
        problem = path_problem(folder) or "is a file, not a calibration folder"
        raise CalibrationError(
            f"{folder}: {problem.replace('file not found', 'calibration folder not found')}; "
            "pass the folder holding left.yaml and right.yaml, or a Kalibr camchain.yaml"
        )
    names = [n for n in ("left.yaml", "right.yaml") if (folder / n).is_file()]
    kalibr = folder / "camchain.yaml"
    if not names and kalibr.is_file():
        return load_kalibr(kalibr)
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
        rig = StereoRig(left, right, T_right_left)
    except CalibrationError as err:
        raise CalibrationError(f"{folder}: {err}") from err
    if kalibr.is_file():
        disagreement = rig_difference(rig, load_kalibr(kalibr))
        if disagreement:
            raise CalibrationError(
                f"{folder}: left.yaml/right.yaml and camchain.yaml describe different rigs "
                f"({disagreement}); one is stale: remove it, or pass the camchain.yaml itself "
                "as --calib"
            )
    return rig


def rig_difference(a: StereoRig, b: StereoRig) -> str:
    """How two rigs differ beyond what a file's rounding explains, "" when they agree.

    Tolerances: 0.1 % in a focal length or 0.5 px in a principal point, 1e-3 in a distortion
    coefficient, 1 mm in the baseline, 1 mrad in the rotation between the cameras.
    """
    for side, ca, cb in (("left", a.left, b.left), ("right", a.right, b.right)):
        if (ca.width, ca.height) != (cb.width, cb.height):
            return f"{side} image {ca.width}x{ca.height} vs {cb.width}x{cb.height}"
        fa, fb = np.diag(ca.K)[:2], np.diag(cb.K)[:2]
        if np.any(np.abs(fa - fb) > 1e-3 * np.abs(fb)):
            return f"{side} focal length {fa.round(1).tolist()} vs {fb.round(1).tolist()} px"
        if np.any(np.abs(ca.K[:2, 2] - cb.K[:2, 2]) > 0.5):
            return f"{side} principal point {ca.K[:2, 2].round(1)} vs {cb.K[:2, 2].round(1)} px"
        n = max(len(ca.D), len(cb.D))
        da, db = np.pad(ca.D, (0, n - len(ca.D))), np.pad(cb.D, (0, n - len(cb.D)))
        if ca.distortion_model != cb.distortion_model or np.any(np.abs(da - db) > 1e-3):
            return f"{side} distortion {ca.distortion_model} {da.round(4)} vs {db.round(4)}"
    ta, tb = a.T_right_left[:3, 3], b.T_right_left[:3, 3]
    if np.linalg.norm(ta - tb) > 1e-3:
        return f"baseline {ta.round(4).tolist()} vs {tb.round(4).tolist()} m"
    dR = a.T_right_left[:3, :3].T @ b.T_right_left[:3, :3]
    angle = float(np.arccos(np.clip((np.trace(dR) - 1) / 2, -1.0, 1.0)))
    if angle > 1e-3:
        return f"rotation between the cameras {np.degrees(angle):.2f} deg apart"
    return ""


def load_stereo_rectification(folder: str | Path) -> Rectification:
    """The rectification stored in a ROS pair (its R and P as they are, Q as OpenCV's)."""
    left, right, R1, R2, P1, P2 = _load_ros_pair(Path(folder))
    try:
        return Rectification.from_projections(left, right, R1, R2, P1, P2)
    except CalibrationError as err:
        raise CalibrationError(f"{folder}: {err}") from err


def save_stereo(rig: StereoRig, folder: str | Path) -> None:
    """Write `left.yaml` and `right.yaml` (ROS format) with the rectification rig.rectify(0).

    Raises:
        ArgumentError: `rig` is not a StereoRig, `folder` not a path or empty.
        OutputError: the folder cannot be written (an existing file, a kernel file system such
            as /proc, no permission).
    """
    if not isinstance(rig, StereoRig):
        raise ArgumentError(
            f"save_stereo takes a StereoRig (e.g. load_stereo(DIR)), got {type(rig).__name__}"
        )
    if not isinstance(folder, (str, Path)) or not str(folder).strip():
        raise ArgumentError(f"save_stereo takes a folder path, got {folder!r}")
    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise OutputError(f"{folder} is an existing file: pass a folder for left.yaml/right.yaml")
    if kernel_filesystem(folder):
        raise OutputError(
            f"{folder} is on a kernel file system (/proc, /sys, /dev), not a place for files: "
            "pass another folder"
        )
    rect = rig.rectify(0.0)
    try:
        save_ros_camera(folder / "left.yaml", rig.left, rect.R1, rect.P1)
        save_ros_camera(folder / "right.yaml", rig.right, rect.R2, rect.P2)
    except OSError as err:
        raise OutputError(
            f"{folder}: cannot write the calibration ({err.strerror or err}); pass a writable "
            "folder"
        ) from err
