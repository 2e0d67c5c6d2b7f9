"""housing.yaml: the flat ports of a stereo rig and the in-air lenses behind them.

A calibration folder with a `housing.yaml` beside `left.yaml`/`right.yaml` describes cameras
behind flat ports: `left.yaml`/`right.yaml` then hold the best pinhole approximation in water
(for ROS tools and the 2D edge stage), `housing.yaml` the exact model the pose stage uses:

    model: flat_port
    T_right_left: 4x4 rows, lens centre to lens centre [m]
    left:
      lens: {camera_name, image_width, image_height, camera_matrix (9, row-major),
             distortion_model, distortion_coefficients}     # calibrated in air
      port: {d0_m, normal (3, camera frame, out into the water), thickness_m, n_glass, n_water}
    right: (the same)
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from pipevision.calib_files._fields import (
    floats,
    make_camera,
    read_yaml,
    require,
    transform_rows,
    write_yaml,
)
from pipevision.camera import CameraModel
from pipevision.errors import CalibrationError
from pipevision.housing import FlatPort, RefractiveCamera, RefractiveRig

HOUSING_FILE = "housing.yaml"  # its name in a calibration folder
_HEADER = "# pipevision flat-port housing: lenses calibrated in air, ports (docs/calibration.md)\n"


def _lens_doc(cam: CameraModel) -> dict[str, Any]:
    return {
        "camera_name": cam.name,
        "image_width": cam.width,
        "image_height": cam.height,
        "camera_matrix": [float(x) for x in cam.K.ravel()],
        "distortion_model": cam.distortion_model,
        "distortion_coefficients": [float(x) for x in cam.D],
    }


def _port_doc(port: FlatPort) -> dict[str, Any]:
    return {
        "d0_m": port.d0_m,
        "normal": [float(x) for x in port.normal],
        "thickness_m": port.thickness_m,
        "n_glass": port.n_glass,
        "n_water": port.n_water,
    }


def save_housing(rig: RefractiveRig, path: str | Path) -> None:
    """Write a RefractiveRig to `path` (a housing.yaml, or a folder to write one into)."""
    path = Path(path)
    if path.is_dir():
        path = path / HOUSING_FILE
    doc = {
        "model": "flat_port",
        "T_right_left": [[float(x) for x in row] for row in rig.T_right_left],
        "left": {"lens": _lens_doc(rig.left.lens), "port": _port_doc(rig.left.port)},
        "right": {"lens": _lens_doc(rig.right.lens), "port": _port_doc(rig.right.port)},
    }
    write_yaml(path, doc, _HEADER)


def _camera_of(doc: object, side: str, path: Path) -> RefractiveCamera:
    if not isinstance(doc, dict):
        raise CalibrationError(f"{path}: {side} must be a mapping with lens and port")
    lens = require(doc, "lens", path, "the in-air lens (camera_matrix, distortion...)", f"{side}.")
    port = require(doc, "port", path, "d0_m, normal, thickness_m, n_glass, n_water", f"{side}.")
    if not isinstance(lens, dict) or not isinstance(port, dict):
        raise CalibrationError(f"{path}: {side}.lens and {side}.port must be mappings")
    pre = f"{side}.lens."
    K = floats(require(lens, "camera_matrix", path, "9 numbers", pre), path, pre + "camera_matrix",
                9, "3x3 row-major")  # fmt: skip
    model = require(lens, "distortion_model", path, "plumb_bob, ...", pre)
    D = floats(require(lens, "distortion_coefficients", path, "the coefficients", pre), path,
                pre + "distortion_coefficients", None, "distortion coefficients")  # fmt: skip
    size = [require(lens, k, path, "pixels", pre) for k in ("image_width", "image_height")]
    cam = make_camera(path, side + ".lens", size[0], size[1], K.reshape(3, 3), D, model,
                  str(lens.get("camera_name", side)))  # fmt: skip
    pre = f"{side}.port."
    values = {}
    for key in ("d0_m", "thickness_m", "n_glass", "n_water"):
        values[key] = float(floats([require(port, key, path, "a number", pre)], path, pre + key,
                                    1, "a number")[0])  # fmt: skip
    normal = floats(require(port, "normal", path, "3 numbers", pre), path, pre + "normal", 3,
                     "the unit normal in the camera frame")  # fmt: skip
    try:
        return RefractiveCamera(cam, FlatPort(normal=normal, **values))
    except CalibrationError as err:
        raise CalibrationError(f"{path}: {side}.port: {err}") from err


def load_housing(path: str | Path) -> RefractiveRig:
    """Read a housing.yaml (or the one in a calibration folder) into a RefractiveRig."""
    path = Path(path)
    if path.is_dir():
        path = path / HOUSING_FILE
    doc = read_yaml(path)
    model = require(doc, "model", path, "flat_port")
    if model != "flat_port":
        raise CalibrationError(f"{path}: model is {model!r}, expected 'flat_port'")
    T = transform_rows(require(doc, "T_right_left", path, "4x4 rows"), path, "T_right_left")
    left = _camera_of(require(doc, "left", path, "lens and port"), "left", path)
    right = _camera_of(require(doc, "right", path, "lens and port"), "right", path)
    try:
        return RefractiveRig(left, right, T)
    except CalibrationError as err:
        raise CalibrationError(f"{path}: {err}") from err


def find_housing(folder: str | Path) -> RefractiveRig | None:
    """The RefractiveRig of a calibration folder's housing.yaml, or None when it has none."""
    path = Path(folder) / HOUSING_FILE
    return load_housing(path) if path.is_file() else None


def check_matches(rig: RefractiveRig, width: int, height: int, where: str) -> None:
    """Raise CalibrationError unless the housing's lenses are for width x height images."""
    if (rig.left.width, rig.left.height) != (width, height):
        raise CalibrationError(
            f"{where}: housing.yaml's lenses are for {rig.left.width}x{rig.left.height} images, "
            f"left.yaml for {width}x{height}; write both from one calibration"
        )


__all__ = ["HOUSING_FILE", "check_matches", "find_housing", "load_housing", "save_housing"]
