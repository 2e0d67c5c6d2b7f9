"""Calibration files: ROS pair and Kalibr round trips, every documented error, calib/sim."""

from __future__ import annotations

import importlib.util
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from scipy.spatial.transform import Rotation

from pipevision.calib_files import (
    SystemExtrinsics,
    load_kalibr,
    load_ros_camera,
    load_stereo,
    load_stereo_rectification,
    load_system_extrinsics,
    save_kalibr,
    save_stereo,
    save_system_extrinsics,
)
from pipevision.camera import DISTORTION_MODELS, CameraModel
from pipevision.errors import CalibrationError
from pipevision.stereo import StereoRig
from pipevision.transforms import make_T

ROOT = Path(__file__).resolve().parent.parent
SIM = ROOT / "calib" / "sim"
N_COEFFS = {"plumb_bob": 5, "rational_polynomial": 8, "equidistant": 4}


def random_rig(model: str, seed: int, k3: bool = True) -> StereoRig:
    """A seeded rig with ~1150 px cameras, small distortion and a ~0.2-0.4 m baseline."""
    rng = np.random.default_rng(seed)
    cams = []
    for name in ("left", "right"):
        f = rng.uniform(1100, 1200)
        K = np.array(
            [[f, 0, rng.uniform(630, 660)], [0, f * rng.uniform(0.999, 1.001), 0], [0] * 3]
        )
        K[1, 2], K[2, 2] = rng.uniform(470, 490), 1.0
        D = rng.normal(0.0, 0.01, N_COEFFS[model])
        if model == "plumb_bob" and not k3:
            D[4] = 0.0
        cams.append(CameraModel(1292, 964, K, D, model, name))
    R = Rotation.from_rotvec(rng.normal(0.0, 0.01, 3)).as_matrix()
    c = np.array([rng.uniform(0.2, 0.4), rng.normal(0, 0.003), rng.normal(0, 0.003)])
    return StereoRig(cams[0], cams[1], make_T(R, -R @ c))


def assert_same_rig(a: StereoRig, b: StereoRig, tol: float = 1e-9) -> None:
    for ca, cb in ((a.left, b.left), (a.right, b.right)):
        assert ca.size == cb.size and ca.distortion_model == cb.distortion_model
        assert np.allclose(ca.K, cb.K, rtol=0, atol=1e-9) and np.allclose(ca.D, cb.D, atol=1e-12)
    # (transforms.rotation_angle uses arccos, which cannot resolve angles below ~1e-8 rad)
    dR = a.T_right_left[:3, :3].T @ b.T_right_left[:3, :3]
    assert Rotation.from_matrix(dR).magnitude() < tol
    assert np.abs(a.T_right_left[:3, 3] - b.T_right_left[:3, 3]).max() < tol


@pytest.mark.parametrize("model", DISTORTION_MODELS)
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_ros_pair_round_trip_recovers_rig(tmp_path: Path, model: str, seed: int) -> None:
    rig = random_rig(model, seed)
    save_stereo(rig, tmp_path)
    back = load_stereo(tmp_path)
    assert_same_rig(rig, back)
    assert back.left.name == "left" and back.right.name == "right"
    # K and D are written with every digit: exactly equal
    assert np.array_equal(back.left.K, rig.left.K) and np.array_equal(back.right.D, rig.right.D)
    rect, stored = rig.rectify(0.0), load_stereo_rectification(tmp_path)
    for name in ("R1", "R2", "P1", "P2", "Q"):
        assert np.allclose(getattr(stored, name), getattr(rect, name), rtol=1e-12, atol=1e-12)


def test_ros_file_layout(tmp_path: Path) -> None:
    save_stereo(random_rig("plumb_bob", 3), tmp_path)
    doc = yaml.safe_load((tmp_path / "right.yaml").read_text())
    assert list(doc) == [
        "image_width",
        "image_height",
        "camera_name",
        "camera_matrix",
        "distortion_model",
        "distortion_coefficients",
        "rectification_matrix",
        "projection_matrix",
    ]
    assert doc["distortion_coefficients"]["cols"] == 5 and doc["projection_matrix"]["cols"] == 4
    cam, R, P = load_ros_camera(tmp_path / "right.yaml")
    assert P[0, 3] < 0 and cam.name == "right" and R.shape == (3, 3)


@pytest.mark.parametrize("model", ["plumb_bob", "equidistant"])
@pytest.mark.parametrize("seed", [0, 1])
def test_kalibr_round_trip_recovers_rig(tmp_path: Path, model: str, seed: int) -> None:
    rig = random_rig(model, seed, k3=False)
    save_kalibr(rig, tmp_path / "camchain.yaml")
    back = load_kalibr(tmp_path / "camchain.yaml")
    assert_same_rig(rig, back, tol=1e-12)
    doc = yaml.safe_load((tmp_path / "camchain.yaml").read_text())
    expected = "radtan" if model == "plumb_bob" else "equidistant"
    assert doc["cam0"]["distortion_model"] == expected and len(doc["cam1"]["T_cn_cnm1"]) == 4
    # a folder holding only camchain.yaml loads through load_stereo
    assert_same_rig(rig, load_stereo(tmp_path), tol=1e-12)


def test_kalibr_refuses_what_it_cannot_hold(tmp_path: Path) -> None:
    with pytest.raises(CalibrationError, match="has k3 = .* Kalibr radtan has only k1 k2 p1 p2"):
        save_kalibr(random_rig("plumb_bob", 0, k3=True), tmp_path / "camchain.yaml")
    with pytest.raises(CalibrationError, match="rational_polynomial, which Kalibr cannot hold"):
        save_kalibr(random_rig("rational_polynomial", 0), tmp_path / "camchain.yaml")
    assert not (tmp_path / "camchain.yaml").exists()


def test_system_extrinsics_round_trip(tmp_path: Path) -> None:
    rng = np.random.default_rng(4)
    ext = SystemExtrinsics(
        make_T(Rotation.random(random_state=1).as_matrix(), rng.normal(size=3)),
        make_T(Rotation.random(random_state=2).as_matrix(), rng.normal(size=3)),
    )
    save_system_extrinsics(ext, tmp_path / "system.yaml")
    text = (tmp_path / "system.yaml").read_text()
    assert text.startswith("# pipevision system extrinsics") and "maps b coordinates into a" in text
    back = load_system_extrinsics(tmp_path / "system.yaml")
    assert np.array_equal(back.T_vehicle_cam, ext.T_vehicle_cam)
    assert np.array_equal(back.T_base_cam, ext.T_base_cam)
    with pytest.raises(CalibrationError, match="T_base_cam: .*not orthonormal"):
        SystemExtrinsics(np.eye(4), np.diag([1.0, 1.0, -1.0, 1.0]))


# -- errors --------------------------------------------------------------------------------------


@pytest.fixture()
def calib_dir(tmp_path: Path) -> Path:
    save_stereo(random_rig("plumb_bob", 5), tmp_path / "c")
    save_kalibr(random_rig("plumb_bob", 5, k3=False), tmp_path / "k" / "camchain.yaml")
    save_system_extrinsics(SystemExtrinsics(np.eye(4), np.eye(4)), tmp_path / "system.yaml")
    return tmp_path


def edit(path: Path, change: Callable[[dict[str, Any]], None]) -> None:
    doc = yaml.safe_load(path.read_text())
    change(doc)
    path.write_text(yaml.safe_dump(doc, sort_keys=False))


def _set(keys: str, value: Any) -> Callable[[dict[str, Any]], None]:
    def change(doc: dict[str, Any]) -> None:
        *parents, last = keys.split(".")
        for k in parents:
            doc = doc[k]
        doc[last] = value

    return change


def _delete(keys: str) -> Callable[[dict[str, Any]], None]:
    def change(doc: dict[str, Any]) -> None:
        *parents, last = keys.split(".")
        for k in parents:
            doc = doc[k]
        del doc[last]

    return change


def _scale_rotation(doc: dict[str, Any]) -> None:
    doc["rectification_matrix"]["data"] = [1.01 * x for x in doc["rectification_matrix"]["data"]]


ROS_ERRORS = [
    ("left", _delete("camera_matrix"), r"left\.yaml: missing field camera_matrix"),
    ("left", _delete("camera_matrix.data"), r"left\.yaml: missing field camera_matrix\.data"),
    ("right", _delete("image_width"), r"right\.yaml: missing field image_width"),
    (
        "left",
        _set("camera_matrix.data", [1.0] * 8),
        r"left\.yaml: camera_matrix\.data has 8 values, expected 9 \(3x3 row-major\)",
    ),
    ("left", _set("camera_matrix.rows", 2), r"left\.yaml: camera_matrix is 2x3, expected 3x3"),
    (
        "right",
        _set("distortion_coefficients.data", [0.1, 0.2, 0.3]),
        r"right\.yaml: distortion_coefficients\.data has 3 values, expected 5",
    ),
    (
        "right",
        _set("distortion_model", "fisheye"),
        r"right\.yaml: distortion_model is 'fisheye', expected one of",
    ),
    ("left", _set("camera_matrix.data", [1.0, "x"] + [0.0] * 7), r"camera_matrix\.data .*non-num"),
    ("right", _set("image_width", 1290), r"left\.yaml is for 1292x964 images but .*right\.yaml"),
    ("left", _set("image_height", -3), r"left\.yaml: image_height must be a positive integer"),
    ("left", _scale_rotation, r"left\.yaml: rectification_matrix is not a rotation"),
    (
        "right",
        _set("projection_matrix", {"rows": 3, "cols": 3, "data": [1.0] * 9}),
        r"right\.yaml: projection_matrix is 3x3, expected 3x4",
    ),
    (
        "right",
        _set("projection_matrix.data", [1.0] * 12),
        r"right\.yaml: projection_matrix must be",
    ),
    (
        "left",
        _set("camera_matrix.data", [1150.0, 2.0, 640, 0, 1150, 480, 0, 0, 1]),
        r"left\.yaml: camera_matrix: .*no skew",
    ),
]


@pytest.mark.parametrize(("side", "change", "match"), ROS_ERRORS)
def test_ros_errors_name_file_and_field(
    calib_dir: Path, side: str, change: Callable, match: str
) -> None:
    edit(calib_dir / "c" / f"{side}.yaml", change)
    with pytest.raises(CalibrationError, match=match):
        load_stereo(calib_dir / "c")


def test_ros_pair_consistency_errors(calib_dir: Path) -> None:
    c = calib_dir / "c"
    left, right = (c / "left.yaml").read_text(), (c / "right.yaml").read_text()
    (c / "left.yaml").write_text(right)
    (c / "right.yaml").write_text(left)
    with pytest.raises(CalibrationError, match=r"left\.yaml: projection_matrix has Tx.*swapped"):
        load_stereo(c)
    (c / "left.yaml").write_text(left)
    (c / "right.yaml").write_text(left)
    with pytest.raises(CalibrationError, match=r"right\.yaml: .*Tx = Ty = 0"):
        load_stereo(c)
    edit(c / "left.yaml", lambda d: d["projection_matrix"]["data"].__setitem__(0, 999.0))
    (c / "right.yaml").write_text(right)
    with pytest.raises(CalibrationError, match=r"right\.yaml: projection_matrix fx', fy', cy'"):
        load_stereo(c)


def test_missing_and_unreadable_files(calib_dir: Path) -> None:
    c = calib_dir / "c"
    with pytest.raises(CalibrationError, match="nowhere: calibration folder not found"):
        load_stereo(calib_dir / "nowhere")
    with pytest.raises(CalibrationError, match=r"left\.yaml: file not found"):
        load_ros_camera(calib_dir / "left.yaml")
    (c / "right.yaml").unlink()
    with pytest.raises(CalibrationError, match=r"c: missing right\.yaml; expected left\.yaml and"):
        load_stereo(c)
    (c / "right.yaml").write_text("camera_matrix: [1, 2\n")
    with pytest.raises(CalibrationError, match=r"right\.yaml: not valid YAML"):
        load_stereo(c)
    (c / "right.yaml").write_text("- just\n- a list\n")
    with pytest.raises(CalibrationError, match=r"right\.yaml: expected a YAML mapping"):
        load_stereo(c)
    with pytest.raises(CalibrationError, match=r"camchain\.yaml: file not found"):
        load_kalibr(c / "camchain.yaml")


def _bad_T(doc: dict[str, Any]) -> None:
    doc["cam1"]["T_cn_cnm1"][0][0] = 1.5


KALIBR_ERRORS = [
    (_delete("cam1"), r"camchain\.yaml: missing field cam1"),
    (_delete("cam1.T_cn_cnm1"), r"camchain\.yaml: missing field cam1\.T_cn_cnm1"),
    (_bad_T, r"camchain\.yaml: cam1\.T_cn_cnm1: .*not orthonormal"),
    (_set("cam1.T_cn_cnm1", [[1.0, 0, 0, 0]] * 3), r"cam1\.T_cn_cnm1 must be a 4x4 list of rows"),
    (_set("cam0.intrinsics", [1.0, 2.0, 3.0]), r"cam0\.intrinsics has 3 values, expected 4"),
    (_set("cam1.distortion_coeffs", [0.0] * 5), r"cam1\.distortion_coeffs has 5 values"),
    (_set("cam0.camera_model", "omni"), r"cam0\.camera_model is 'omni', expected 'pinhole'"),
    (_set("cam0.distortion_model", "fov"), r"cam0\.distortion_model is 'fov'"),
    (_set("cam1.resolution", [1280, 960]), r"camchain\.yaml: .*1292x964 but right .*1280x960"),
    (_delete("cam0.resolution"), r"missing field cam0\.resolution"),
]


@pytest.mark.parametrize(("change", "match"), KALIBR_ERRORS)
def test_kalibr_errors_name_file_and_field(calib_dir: Path, change: Callable, match: str) -> None:
    edit(calib_dir / "k" / "camchain.yaml", change)
    with pytest.raises(CalibrationError, match=match):
        load_stereo(calib_dir / "k")


@pytest.mark.parametrize(
    ("change", "match"),
    [
        (_delete("T_base_cam"), r"system\.yaml: missing field T_base_cam"),
        (_set("T_vehicle_cam", [[1.0, 0.0]]), r"system\.yaml: T_vehicle_cam must be a 4x4 list"),
        (_set("T_base_cam", (2 * np.eye(4)).tolist()), r"system\.yaml: T_base_cam: .*orthonormal"),
    ],
)
def test_system_extrinsics_errors(calib_dir: Path, change: Callable, match: str) -> None:
    edit(calib_dir / "system.yaml", change)
    with pytest.raises(CalibrationError, match=match):
        load_system_extrinsics(calib_dir / "system.yaml")


def test_numbers_written_as_strings_by_other_tools_are_read(calib_dir: Path) -> None:
    # PyYAML (YAML 1.1) reads 1e-5 (no dot) as a string; other writers produce such numbers
    path = calib_dir / "c" / "left.yaml"
    text = path.read_text()
    data = "data: [-0.085, 0.062, 0.0004, -0.0003, 0.0]"
    doc = yaml.safe_load(text)
    doc["distortion_coefficients"]["data"] = [0.0] * 5
    path.write_text(
        yaml.safe_dump(doc, default_flow_style=None).replace(
            "data: [0.0, 0.0, 0.0, 0.0, 0.0]", "data: [1e-5, -2e-3, 0, 0, 0]"
        )
    )
    assert isinstance(yaml.safe_load(path.read_text())["distortion_coefficients"]["data"][0], str)
    cam, _, _ = load_ros_camera(path)
    assert cam.D.tolist() == [1e-5, -2e-3, 0.0, 0.0, 0.0]
    assert data not in path.read_text()


# -- the committed simulated calibration ---------------------------------------------------------


def _load_tool() -> Any:
    spec = importlib.util.spec_from_file_location(
        "make_sim_calib", ROOT / "tools/make_sim_calib.py"
    )
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_sim_calibration_loads_with_its_documented_values() -> None:
    rig = load_stereo(SIM)
    assert rig.baseline == pytest.approx(0.28, abs=0.005)
    assert rig.left.size == rig.right.size == (1292, 964)
    assert (rig.left.fx, rig.left.fy, rig.left.cx, rig.left.cy) == (1150.0, 1149.2, 648.4, 479.1)
    assert (rig.right.fx, rig.right.fy, rig.right.cx, rig.right.cy) == (
        1152.3,
        1151.6,
        641.7,
        484.6,
    )
    assert rig.left.D.tolist() == [-0.085, 0.062, 0.0004, -0.0003, 0.0]
    assert rig.right.D.tolist() == [-0.079, 0.055, -0.0002, 0.0005, 0.0]
    # the right camera sits +0.28 m along the left x axis, rotated by ~(0.004, -0.006, 0.002) rad
    assert rig.T_left_right[:3, 3] == pytest.approx([0.28, 0.002, -0.0015], abs=1e-9)
    rotvec = Rotation.from_matrix(rig.T_right_left[:3, :3]).as_rotvec()
    assert rotvec == pytest.approx([0.004, -0.006, 0.002], abs=1e-9)
    assert_same_rig(rig, load_kalibr(SIM / "camchain.yaml"))


def test_sim_files_equal_the_generator_output(tmp_path: Path) -> None:
    tool = _load_tool()
    assert_same_rig(load_stereo(SIM), tool.sim_rig(), tol=1e-12)
    assert tool.main(["--out", str(tmp_path)]) == 0
    for name in tool.FILES:
        fresh, committed = (yaml.safe_load((d / name).read_text()) for d in (tmp_path, SIM))
        # equal to ~15 digits: a different CPU may round OpenCV's last bit differently
        assert _numbers(fresh) == pytest.approx(_numbers(committed), rel=1e-12, abs=1e-12)
        assert _keys(fresh) == _keys(committed)
    assert tool.main(["--out", str(tmp_path), "--check"]) == 0
    edit(tmp_path / "left.yaml", _set("camera_name", "other"))
    assert tool.main(["--out", str(tmp_path), "--check"]) == 1


def _numbers(node: Any) -> list[float]:
    if isinstance(node, dict):
        return [x for v in node.values() for x in _numbers(v)]
    if isinstance(node, list):
        return [x for v in node for x in _numbers(v)]
    return [float(node)] if isinstance(node, int | float) else []


def _keys(node: Any) -> list[str]:
    if isinstance(node, dict):
        return [f"{k}={v}" if isinstance(v, str) else k for k, v in node.items()] + [
            x for v in node.values() for x in _keys(v)
        ]
    return []


def test_six_digit_ros_files_load_with_snapped_rotations(calib_dir: Path) -> None:
    # ROS tools often write ~6 significant digits and older files omit distortion_model
    c = calib_dir / "c"
    exact = load_stereo(c)
    for side in ("left", "right"):

        def round_all(doc: dict[str, Any]) -> None:
            for key in ("camera_matrix", "rectification_matrix", "projection_matrix"):
                doc[key]["data"] = [float(f"{x:.6g}") for x in doc[key]["data"]]
            del doc["distortion_model"]

        edit(c / f"{side}.yaml", round_all)
    rig = load_stereo(c)
    R = rig.T_right_left[:3, :3]
    assert np.abs(R.T @ R - np.eye(3)).max() < 1e-14
    assert rig.left.distortion_model == "plumb_bob"
    assert rig.baseline == pytest.approx(exact.baseline, rel=1e-4)
    rect = load_stereo_rectification(c)
    assert np.abs(rect.R1.T @ rect.R1 - np.eye(3)).max() < 1e-14
