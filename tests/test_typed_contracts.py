"""Typed contracts between the layers: sources and processors meet their Protocols, nobody probes.

Three checks over `pipevision/**/*.py`, read with `ast`:

- every frame source is a `FrameSource` and the pipeline is a `Processor`, complete when built
  (`isinstance` with the runtime-checkable Protocols; mypy checks the same statically where the
  applications return them: `open_source(...) -> FrameSource`, `pipeline_processor(...) ->
  Processor`);
- no module probes a source, a processor or a detection with `getattr` / `hasattr` / `setattr`
  (reflection over dataclass fields, over a module or over a foreign library's objects stays);
- `Any` in the signatures of domain functions stays within `ANY_ALLOWED` (at most 10).

What counts as `Any` in a signature: a parameter annotated with a bare `Any` and a bare `-> Any`
return. A `dict[str, Any]` / `Mapping[str, Any]` is a JSON object (a row, a message, a
manifest record: the process and file boundaries), whose values really are arbitrary, and is
not counted; `**kwargs: Any` (options passed through, as STYLE.md section 4 says) neither. The
modules of `FOREIGN` are not domain code: their values are another library's untyped objects
or arbitrary documents, and each says which.
"""

from __future__ import annotations

import ast
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
PACKAGE = REPO / "pipevision"

# module (path from the repository) or "module:function" -> why `Any` is right there
FOREIGN: dict[str, str] = {
    "pipevision/dataclass_yaml.py": "reflection over any dataclass and any YAML value",
    "pipevision/calib_files/_fields.py": "values of a YAML document, checked here",
    "pipevision/user_files.py": "a YAML document the caller checks (any YAML value)",
    "pipevision/provenance.py": "any value made JSON (to_jsonable) and JSON documents",
    "pipevision/json_types.py": "any JSON value (NaN -> null)",
    "pipevision/io/bags/reader.py": "rosbags messages (deserialised, untyped) and readers",
    "pipevision/io/bags/views.py": "rosbags readers and their mcap / ROS 1 chunk objects",
    "pipevision/io/bags/signals.py": "rosbags messages (JointState, Imu, Odometry)",
    "pipevision/io/bags/stamps.py": "the rosbags message a matched pair carries",
    "pipevision/io/bags/writer.py": "rosbags typestore messages, built by name",
    "pipevision/io/bags/source.py:_checked": "the two rosbags Image messages of a pair",
    "pipevision/io/bags/source.py:_pair": "the two rosbags Image messages of a pair",
    "pipevision/io/rerun/entities.py": "rerun archetypes and entity paths",
    "pipevision/sim/render/meshes.py": "open3d tensor meshes (no type stubs)",
    "pipevision/sim/render/lighting.py": "an open3d RaycastingScene (no type stubs)",
    "pipevision/sim/render/renderer.py:add": "an open3d tensor mesh (no type stubs)",
    "pipevision/runs/cluster.py": "Dask workers and their plugins' hooks",
    "pipevision/runs/campaign_table.py": "a matplotlib Axes (optional dependency)",
    "pipevision/__init__.py": "module __getattr__: any public name, loaded lazily",
    "pipevision/calibration/__init__.py": "module __getattr__: any public name, loaded lazily",
    "pipevision/cli/main.py": "sys.unraisablehook's argument",
}

# "module:function:parameter" (or ":return") of domain code -> why it is still `Any`
ANY_ALLOWED: dict[str, str] = {
    "pipevision/control/dcl.py:_of_default_vehicle:return": (
        "a dataclasses.field() whose default comes from the vehicle's model: typed as the "
        "field it fills, which differs per field"
    ),
    "pipevision/sim/plant/navigation.py:_of_default_plant:return": (
        "a dataclasses.field() whose default comes from the plant's model (as above)"
    ),
    "pipevision/runs/processes.py:_last:return": (
        "the last value of a key in a process's JSON status lines: a summary object or a text"
    ),
}
MAX_ALLOWED = 10

# names that hold a source, a processor, a perception or a detection in the package
PROBED = {"source", "src", "frames", "process", "processor", "pipeline", "perception", "raw"}
PROBED |= {"detection", "det", "_process", "_pipeline"}
# members of the contracts: reading one by name means the contract is not typed
CONTRACT_MEMBERS = {"rig", "faults", "truths", "close", "last", "config", "cfg", "pending"}
CONTRACT_MEMBERS |= {"compressed", "last_detection", "stereo2d", "process"}


def _modules() -> list[tuple[str, ast.Module]]:
    return [
        (str(p.relative_to(REPO)), ast.parse(p.read_text(), str(p)))
        for p in sorted(PACKAGE.rglob("*.py"))
    ]


def _is_any(node: ast.expr | None) -> bool:
    return (isinstance(node, ast.Name) and node.id == "Any") or (
        isinstance(node, ast.Attribute) and node.attr == "Any"
    )


def any_in_signatures() -> list[str]:
    """ "module:function:parameter" (":return") of every bare `Any` outside `FOREIGN`."""
    found = []
    for path, tree in _modules():
        if path in FOREIGN:
            continue
        for node in ast.walk(tree):
            if not isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                continue
            if f"{path}:{node.name}" in FOREIGN:
                continue
            a = node.args
            for arg in (*a.posonlyargs, *a.args, *a.kwonlyargs):
                if _is_any(arg.annotation):
                    found.append(f"{path}:{node.name}:{arg.arg}")
            if _is_any(node.returns):
                found.append(f"{path}:{node.name}:return")
    return found


def _name_of(node: ast.expr) -> str | None:
    if isinstance(node, ast.Name):
        return node.id
    if isinstance(node, ast.Attribute):
        return node.attr
    return None


def probes() -> list[str]:
    """getattr / hasattr / setattr of a contract member, or on a source, processor, detection."""
    found = []
    for path, tree in _modules():
        for node in ast.walk(tree):
            if not (
                isinstance(node, ast.Call)
                and isinstance(node.func, ast.Name)
                and node.func.id in ("getattr", "hasattr", "setattr")
                and len(node.args) >= 2
            ):
                continue
            target, member = _name_of(node.args[0]), node.args[1]
            key = member.value if isinstance(member, ast.Constant) else None
            if target in PROBED or key in CONTRACT_MEMBERS:
                found.append(f"{path}:{node.lineno}: {ast.unparse(node)}")
    return found


def test_any_in_domain_signatures_is_within_the_allowlist():
    assert len(ANY_ALLOWED) <= MAX_ALLOWED
    found = any_in_signatures()
    extra = sorted(set(found) - set(ANY_ALLOWED))
    assert not extra, (
        f"{len(extra)} domain signatures use Any: type them (a Protocol, the dataclass, "
        "np.ndarray), or, if the value really is arbitrary, add it to ANY_ALLOWED with the "
        "reason:\n" + "\n".join(extra)
    )
    stale = sorted(set(ANY_ALLOWED) - set(found))
    assert not stale, f"typed now: remove from ANY_ALLOWED: {stale}"


def test_the_counter_sees_any_where_it_is():
    tree = ast.parse("def f(a: Any, b: int, *, c: typing.Any) -> Any: ...")
    fn = tree.body[0]
    assert isinstance(fn, ast.FunctionDef)
    args = [arg for arg in (*fn.args.args, *fn.args.kwonlyargs) if _is_any(arg.annotation)]
    assert [a.arg for a in args] == ["a", "c"] and _is_any(fn.returns)


def test_no_module_probes_sources_or_processors():
    found = probes()
    assert not found, (
        "read the contracts' typed members (FrameSource, Processor, Perception) instead of "
        "probing:\n" + "\n".join(found)
    )


def test_every_source_is_a_frame_source_complete_when_built(tmp_path):
    import cv2

    from pipevision.io.bags.source import BagSource
    from pipevision.io.sources import ImageFolderSource, ListSource
    from pipevision.io.stream.frames import SimSource
    from pipevision.sim.render.render_source import RenderSource, make_sample_bag
    from pipevision.vision.frame import StereoFrame
    from pipevision.vision.frame_source import FrameSource

    for side in ("left", "right"):
        (tmp_path / side).mkdir()
        cv2.imwrite(str(tmp_path / side / "0.png"), np.zeros((4, 4, 3), np.uint8))
    img = np.zeros((4, 4, 3), np.uint8)
    bag = make_sample_bag(tmp_path / "s.mcap", n=2)
    sources = [
        BagSource(bag),
        ImageFolderSource(tmp_path),
        ListSource([StereoFrame(img, img, 0)]),
        RenderSource(n=1, scale=0.125),
        SimSource(f"ipc://{tmp_path}/frames.ipc", idle_timeout_s=0.01, first_timeout_s=0.01),
    ]
    for source in sources:
        with source as s:
            assert isinstance(s, FrameSource), type(s).__name__
            assert len(s.faults) == 0 and (s.truths is None) == (type(s) is not RenderSource)
            frames = list(s)
            assert all(isinstance(f, StereoFrame) for f in frames)
        s.close()  # closing twice is harmless
    assert sources[3].rig is not None and sources[0].rig is None


def test_the_pipeline_is_a_processor_and_a_stand_in_is_refused_unless_it_is_one(tmp_path):
    from pipevision.errors import UsageError
    from pipevision.runs.processor_factory import build_processor, pipeline_processor
    from pipevision.sim.render.files import DEFAULT_CALIB
    from pipevision.vision.processor import Processor

    process = pipeline_processor(Path(DEFAULT_CALIB))
    assert isinstance(process, Processor) and process.cfg is not None and process.cfg.track_pose

    def old_style(calib_dir: Path):  # a factory of a callable returning JSON
        return lambda frame: {"detected": False}

    with pytest.raises(UsageError, match=r"expected a Processor: an object with process\(frame"):
        build_processor(old_style, tmp_path)
