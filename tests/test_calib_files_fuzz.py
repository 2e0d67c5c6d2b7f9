"""Property-based tests of the calibration readers: any mangled file is a CalibrationError.

Each test starts from a valid file written by the package (the ROS pair and the Kalibr
camchain of calib/sim, a system extrinsics file) and mangles it: a random node replaced by a
random YAML value (None, bools, huge ints, NaN, inf, strings, lists, maps), a key deleted, a
list where a map is expected, the text cut short, bytes flipped, garbage bytes, an empty file.
The reader must then either return a result or raise CalibrationError (a PipevisionError);
any other exception is a bug.
"""

from __future__ import annotations

import copy
import functools
import os
import shutil
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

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
from pipevision.errors import CalibrationError, PipevisionError
from pipevision.transforms import make_T, rot_z

REPO = Path(__file__).resolve().parents[1]
# PIPEVISION_FUZZ_EXAMPLES=5000 for a long search (the default keeps the suite fast)
FUZZ = settings(
    max_examples=int(os.environ.get("PIPEVISION_FUZZ_EXAMPLES", "60")),
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)

_text = st.text(st.characters(blacklist_categories=("Cs",)), max_size=12)
_scalars = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(),
    st.integers(min_value=-(10**400), max_value=10**400),
    st.floats(allow_nan=True, allow_infinity=True),
    _text,
    st.sampled_from(["1e-5", "nan", "3", "plumb_bob", "radtan", "pinhole", ""]),
)
_values = st.recursive(
    _scalars,
    lambda inner: st.one_of(
        st.lists(inner, max_size=17),
        st.dictionaries(st.one_of(_text, st.integers()), inner, max_size=5),
    ),
    max_leaves=20,
)


def _paths(node: Any, prefix: tuple = ()) -> list[tuple]:
    """Every path (keys and indices) to a node of a YAML document, the root included."""
    out = [prefix]
    items = (
        node.items()
        if isinstance(node, dict)
        else enumerate(node)
        if isinstance(node, list)
        else ()
    )
    for k, v in items:
        out += _paths(v, (*prefix, k))
    return out


def _replace(doc: Any, path: tuple, value: Any) -> Any:
    if not path:
        return value
    parent = doc
    for k in path[:-1]:
        parent = parent[k]
    parent[path[-1]] = value
    return doc


def _delete(doc: Any, path: tuple) -> Any:
    if not path:
        return None
    parent = doc
    for k in path[:-1]:
        parent = parent[k]
    del parent[path[-1]]
    return doc


@st.composite
def mangled_text(draw: st.DrawFn, text: str) -> bytes:
    """The YAML `text` with one mangling applied, as bytes."""
    kinds = ["replace"] * 4 + ["delete", "as_list"] * 2 + ["cut", "flip", "garbage", "empty"]
    kind = draw(st.sampled_from(kinds))
    data = text.encode()
    if kind == "cut":
        return data[: draw(st.integers(0, len(data) - 1))]
    if kind == "flip":
        b = bytearray(data)
        for _ in range(draw(st.integers(1, 8))):
            b[draw(st.integers(0, len(b) - 1))] = draw(st.integers(0, 255))
        return bytes(b)
    if kind == "garbage":
        return draw(st.binary(max_size=200))
    if kind == "empty":
        return b""
    doc = yaml.safe_load(text)
    paths = _paths(doc)
    keyed = [q for q in paths if not q or isinstance(q[-1], str)]  # fields, not list items
    path = draw(st.sampled_from(keyed if draw(st.integers(0, 3)) else paths))
    if kind == "replace":
        doc = _replace(doc, path, draw(_values))
    elif kind == "delete":
        doc = _delete(doc, path)
    else:  # a map or list turned into a list of its values (or a scalar into a list)
        node = doc
        for k in path:
            node = node[k]
        listed = list(node.values()) if isinstance(node, dict) else [node]
        doc = _replace(doc, path, listed)
    return yaml.safe_dump(doc, allow_unicode=True).encode()


def _assert_result_or_calibration_error(load: Any, *args: Any) -> None:
    try:
        load(*args)
    except CalibrationError:
        pass
    except PipevisionError as err:  # any other of ours is still "clear", but say so
        pytest.fail(f"expected CalibrationError, got {type(err).__name__}: {err}")


@functools.cache
def _valid() -> dict[str, str]:
    """The texts of valid files: calib/sim's ROS pair and camchain, a system extrinsics file."""
    rig = load_stereo(REPO / "calib" / "sim")
    d = Path(tempfile.mkdtemp())
    save_stereo(rig, d)
    save_kalibr(rig, d / "camchain.yaml")
    T = make_T(rot_z(0.3), [0.1, -0.2, 0.3])
    save_system_extrinsics(SystemExtrinsics(T, T @ T), d / "system.yaml")
    names = ("left.yaml", "right.yaml", "camchain.yaml", "system.yaml")
    texts = {n: (d / n).read_text() for n in names}
    shutil.rmtree(d)
    return texts


_READERS = {
    "left.yaml": load_ros_camera,
    "right.yaml": load_ros_camera,
    "camchain.yaml": load_kalibr,
    "system.yaml": load_system_extrinsics,
}


@pytest.mark.parametrize("name", list(_READERS))
@FUZZ
@given(data=st.data())
def test_each_file(tmp_path, name, data):
    path = tmp_path / name
    path.write_bytes(data.draw(mangled_text(_valid()[name])))
    _assert_result_or_calibration_error(_READERS[name], path)
    if name == "camchain.yaml":  # alone in a folder: load_stereo falls back to it
        _assert_result_or_calibration_error(load_stereo, tmp_path)


@FUZZ
@given(data=st.data())
def test_ros_pair_folder(tmp_path, data):
    valid = _valid()
    side = data.draw(st.sampled_from(["left.yaml", "right.yaml"]))
    other = "right.yaml" if side == "left.yaml" else "left.yaml"
    (tmp_path / other).write_text(valid[other])
    (tmp_path / side).write_bytes(data.draw(mangled_text(valid[side])))
    _assert_result_or_calibration_error(load_stereo, tmp_path)
    _assert_result_or_calibration_error(load_stereo_rectification, tmp_path)


@FUZZ
@given(value=_values)
def test_any_yaml_document(tmp_path, value):
    """A whole file of random YAML, read by each reader."""
    for name in ("left.yaml", "camchain.yaml", "system.yaml"):
        (tmp_path / name).write_text(yaml.safe_dump(value, allow_unicode=True))
    _assert_result_or_calibration_error(load_ros_camera, tmp_path / "left.yaml")
    _assert_result_or_calibration_error(load_kalibr, tmp_path / "camchain.yaml")
    _assert_result_or_calibration_error(load_system_extrinsics, tmp_path / "system.yaml")


_DUMPER = getattr(yaml, "CSafeDumper", yaml.SafeDumper)
_NASTY = [None, True, 0, -1, 10**400, float("nan"), float("inf"), "", "x", "1e-5", [], [1],
          [[1, 2], [3]], {}, {"rows": 3}, [None] * 16]  # fmt: skip


@pytest.mark.parametrize("name", list(_READERS))
def test_every_field_replaced_by_every_nasty_value(tmp_path, name):
    """Exhaustive where the random search is thin: each field (and the root) of each file
    replaced by each of a few nasty values, or deleted."""
    doc0 = yaml.safe_load(_valid()[name])
    path = tmp_path / name
    n = 0
    for field_path in _paths(doc0):
        if field_path and not isinstance(field_path[-1], str):
            continue  # list items are covered by the random search
        docs = [_replace(copy.deepcopy(doc0), field_path, v) for v in _NASTY]
        docs.append(_delete(copy.deepcopy(doc0), field_path))
        for doc in docs:
            path.write_text(yaml.dump(doc, Dumper=_DUMPER))
            _assert_result_or_calibration_error(_READERS[name], path)
            n += 1
    assert n >= 3 * (len(_NASTY) + 1)  # system.yaml has the fewest fields: 3


@pytest.mark.parametrize(
    "name, text, words",
    [
        ("left.yaml", "image_width: 8\nimage_height: 6\ncamera_matrix: [1, 2]\n", "mapping"),
        ("left.yaml", b"\x80\x81garbage: [", "not UTF-8"),
        ("left.yaml", "a: 2001-13-45\n", "not valid YAML"),
        ("left.yaml", "", "left.yaml is empty"),
        ("left.yaml", "- 1\n- 2\n", "got list"),
        ("system.yaml", "T_vehicle_cam: [[1, 0, 0], [0, 1, 0], [0, 0, 1]]\n", "4x4"),
        ("camchain.yaml", "cam0: [1, 2]\n", "cam0 must be a mapping"),
    ],
)
def test_typical_manglings_name_the_problem(tmp_path, name, text, words):
    path = tmp_path / name
    path.write_bytes(text if isinstance(text, bytes) else text.encode())
    with pytest.raises(CalibrationError, match=words) as err:
        _READERS[name](path)
    assert str(path) in str(err.value)


def test_a_nan_in_the_camera_matrix_names_the_field(tmp_path):
    doc = yaml.safe_load(_valid()["left.yaml"])
    doc["camera_matrix"]["data"][0] = float("nan")
    (tmp_path / "left.yaml").write_text(yaml.safe_dump(doc))
    with pytest.raises(CalibrationError, match="camera_matrix.data has non-finite"):
        load_ros_camera(tmp_path / "left.yaml")
    assert np.isnan(doc["camera_matrix"]["data"][0])
