"""Kalibr camchain.yaml: a pinhole stereo pair, cam0 = left, cam1 = right.

T_cn_cnm1 maps cam0 points into cam1 (so it is `T_right_left`); radtan has 4 coefficients
(k1 k2 p1 p2), equidistant 4.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from pipevision.calib_files._fields import (
    floats,
    make_camera,
    mapping,
    read_yaml,
    require,
    short,
    transform_rows,
    write_yaml,
)
from pipevision.camera import CameraModel
from pipevision.errors import CalibrationError
from pipevision.stereo import StereoRig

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
    write_yaml(path, doc)


def load_kalibr(path: str | Path) -> StereoRig:
    """Read cam0 (left) and cam1 (right) of a Kalibr camchain.yaml (pinhole, radtan/equidistant)."""
    path = Path(path)
    doc = read_yaml(path)
    extra = sorted(k for k in doc if str(k).startswith("cam") and k not in ("cam0", "cam1"))
    if extra:
        raise CalibrationError(
            f"{path}: a camchain of {len(extra) + 2} cameras (cam0, cam1, {', '.join(extra)}); "
            "pipevision uses one stereo pair: write a camchain with only the pair's cam0 (left) "
            "and cam1 (right)"
        )
    cams = []
    for i, name in enumerate(("left", "right")):
        what = "a camera mapping (Kalibr camchain with 2 cameras)"
        node = mapping(require(doc, f"cam{i}", path, what), path, f"cam{i}", what)
        p = f"cam{i}."
        model = require(node, "camera_model", path, "pinhole", p)
        if model != "pinhole":
            raise CalibrationError(
                f"{path}: cam{i}.camera_model is {short(model)}, expected 'pinhole' (omni, eucm "
                "and ds cameras are not supported)"
            )
        intrinsics = require(node, "intrinsics", path, "[fu, fv, pu, pv]", p)
        fu, fv, pu, pv = floats(intrinsics, path, f"cam{i}.intrinsics", 4, "fu, fv, pu, pv")
        dist = require(node, "distortion_model", path, "radtan or equidistant", p)
        if dist not in ("radtan", "equidistant", "none"):
            raise CalibrationError(
                f"{path}: cam{i}.distortion_model is {short(dist)}, expected radtan or equidistant"
            )
        if dist == "none":
            D = np.zeros(5)
        else:
            coeffs = require(node, "distortion_coeffs", path, "4 numbers", p)
            D = floats(coeffs, path, f"cam{i}.distortion_coeffs", 4, f"4 coefficients for {dist}")
        res = require(node, "resolution", path, "[width, height]", p)
        w, h = floats(res, path, f"cam{i}.resolution", 2, "width, height [px]")
        if w != round(w) or h != round(h) or w <= 0 or h <= 0:
            raise CalibrationError(
                f"{path}: cam{i}.resolution must be positive integers, got {short(res)}"
            )
        model_name = "equidistant" if dist == "equidistant" else "plumb_bob"
        K = np.array([[fu, 0.0, pu], [0.0, fv, pv], [0.0, 0.0, 1.0]])
        cams.append(make_camera(path, f"cam{i}", int(w), int(h), K, D, model_name, name))
    T = require(doc["cam1"], "T_cn_cnm1", path, "a 4x4 transform (cam0 to cam1)", "cam1.")
    T_right_left = transform_rows(T, path, "cam1.T_cn_cnm1")
    try:
        return StereoRig(cams[0], cams[1], T_right_left)
    except CalibrationError as err:
        raise CalibrationError(f"{path}: {err}") from err
