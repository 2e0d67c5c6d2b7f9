"""Provenance of output folders: `manifest.json` records what made the files beside it.

A record holds the package that wrote it (version, and the git commit when the package runs
from a git checkout), a content hash of the calibration (sha256 of the calibration files'
bytes, or of the camera_info fields a calibration was derived from), the full configuration
(dataclasses as JSON) and the inputs (absolute paths, sizes, mtimes). `record_changes` compares
two records and says, one line per difference, what changed; a resumable command refuses to
add to results made with other inputs (`ProvenanceError`). docs/io.md describes the format.
"""

from __future__ import annotations

import dataclasses
import datetime
import enum
import fcntl
import functools
import hashlib
import json
import math
import os
import subprocess
from collections.abc import Iterable, Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from pipevision.errors import CalibrationError, ProvenanceError

MANIFEST_NAME = "manifest.json"
MANIFEST_VERSION = 1
# The files of a calibration folder that calib_files reads (in this order of preference).
CALIBRATION_FILES = ("left.yaml", "right.yaml", "camchain.yaml", "system_extrinsics.yaml")


@functools.lru_cache(maxsize=1)
def package_info() -> dict[str, Any]:
    """{"name", "version", "git_commit", "git_dirty"} of the running pipevision.

    The commit is given only when the package's own folder is the top of a git checkout's
    `pipevision/` (not when an installed copy merely lies inside some other repository).
    """
    from importlib import metadata

    try:
        version = metadata.version("pipevision")
    except metadata.PackageNotFoundError:
        version = "unknown"
    root = Path(__file__).resolve().parent.parent
    commit, dirty = None, None
    try:
        top = _git(root, "rev-parse", "--show-toplevel")
        if top and Path(top).resolve() == root:
            commit = _git(root, "rev-parse", "HEAD")
            dirty = bool(_git(root, "status", "--porcelain", "--untracked-files=no"))
    except (OSError, subprocess.SubprocessError):
        pass
    return {"name": "pipevision", "version": version, "git_commit": commit, "git_dirty": dirty}


def _git(cwd: Path, *args: str) -> str:
    out = subprocess.run(
        ["git", "-C", str(cwd), *args], capture_output=True, text=True, timeout=10, check=True
    )
    return out.stdout.strip()


def to_jsonable(value: Any) -> Any:
    """`value` in JSON types: dataclasses to dicts, paths to strings, arrays to lists."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: to_jsonable(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, Mapping):
        return {str(k): to_jsonable(v) for k, v in value.items()}
    if isinstance(value, Path):
        return str(value)
    if isinstance(value, enum.Enum):
        return to_jsonable(value.value)
    if isinstance(value, np.ndarray):
        return to_jsonable(value.tolist())
    if isinstance(value, list | tuple | set | frozenset):
        items = sorted(value, key=repr) if isinstance(value, set | frozenset) else value
        return [to_jsonable(v) for v in items]
    if isinstance(value, np.generic):
        return to_jsonable(value.item())
    if isinstance(value, float) and not math.isfinite(value):
        return repr(value)  # JSON has no nan/inf; keep them comparable
    if value is None or isinstance(value, bool | int | float | str):
        return value
    return repr(value)


def sha256_of(files: Mapping[str, Path]) -> str:
    """sha256 over the names and bytes of files, in name order (renaming one changes it)."""
    h = hashlib.sha256()
    for name in sorted(files):
        data = Path(files[name]).read_bytes()
        h.update(f"{name}\0{len(data)}\0".encode())
        h.update(data)
    return h.hexdigest()


def calibration_record(calib: str | Path) -> dict[str, Any]:
    """The calibration part of a record for a calibration folder (or a camchain.yaml file).

    Raises:
        CalibrationError: the path does not exist or holds no calibration file.
    """
    path = Path(calib)
    if path.is_file():
        files = {path.name: path}
    elif path.is_dir():
        files = {n: path / n for n in CALIBRATION_FILES if (path / n).is_file()}
    else:
        raise CalibrationError(f"calibration {path} not found; pass an existing --calib folder")
    if not files:
        raise CalibrationError(
            f"{path}: no calibration file in it (expected {', '.join(CALIBRATION_FILES[:3])})"
        )
    return {
        "source": "files",
        "path": str(path.resolve()),
        "sha256": sha256_of(files),
        "files": {n: hashlib.sha256(p.read_bytes()).hexdigest() for n, p in files.items()},
    }


def camera_info_record(infos: Mapping[str, Mapping[str, Any]], topics: Any = None) -> dict:
    """The calibration part of a record for a rig derived from camera_info fields.

    The hash covers each side's size, distortion model, K, D, R and P (as JSON, floats exact).
    """
    keys = ("width", "height", "distortion_model", "K", "D", "R", "P")
    doc = {side: {k: to_jsonable(infos[side][k]) for k in keys} for side in sorted(infos)}
    text = json.dumps(doc, sort_keys=True, separators=(",", ":"))
    out: dict[str, Any] = {
        "source": "camera_info",
        "sha256": hashlib.sha256(text.encode()).hexdigest(),
    }
    if topics is not None:
        out["topics"] = to_jsonable(topics)
    return out


SAMPLE_BYTES, SAMPLES, TAIL_BYTES = 1 << 16, 16, 1 << 20  # what sampled_sha256 reads


def sampled_sha256(path: str | Path) -> str:
    """sha256 of a file's size, 16 evenly spaced 64 KiB samples and its last 1 MiB.

    Cheap for a bag of any size (at most 2 MiB read) and different for another recording that
    happens to have the same name, size and mtime: a bag's index (ROS 1's chunk infos, the mcap
    summary) lies in its tail, and the samples cover its messages.
    """
    h = hashlib.sha256()
    with open(path, "rb") as f:
        size = os.fstat(f.fileno()).st_size
        h.update(size.to_bytes(8, "little"))
        tail = max(0, size - TAIL_BYTES)
        stops = {min(size, (size * i) // SAMPLES) for i in range(SAMPLES)}
        for start in sorted(stops | {tail}):
            f.seek(start)
            h.update(f.read(TAIL_BYTES if start == tail else SAMPLE_BYTES))
    return h.hexdigest()


def input_record(path: str | Path) -> dict[str, Any]:
    """{"path", "size", "mtime_ns", "sampled_sha256"} of a file; a folder lists its files too.

    The content is identified by `sampled_sha256` (a folder's by that of its files' hashes),
    so a resume into the rows of another recording with the same name, size and mtime is
    refused (`record_changes`).
    """
    p = Path(path).resolve()
    st = p.stat()
    if not p.is_dir():
        return {
            "path": str(p),
            "size": st.st_size,
            "mtime_ns": st.st_mtime_ns,
            "sampled_sha256": sampled_sha256(p),
        }
    files: dict[str, dict[str, Any]] = {}
    for f in sorted(x for x in p.rglob("*") if x.is_file()):
        s = f.stat()
        files[str(f.relative_to(p))] = {
            "size": s.st_size,
            "mtime_ns": s.st_mtime_ns,
            "sampled_sha256": sampled_sha256(f),
        }
    size = sum(v["size"] for v in files.values())
    mtime = max((v["mtime_ns"] for v in files.values()), default=st.st_mtime_ns)
    return {"path": str(p), "size": size, "mtime_ns": mtime, "files": files}


def make_record(
    kind: str,
    config: Any,
    calibration: Mapping[str, Any] | None,
    inputs: Iterable[str | Path | Mapping[str, Any]] = (),
    **extra: Any,
) -> dict[str, Any]:
    """A provenance record: who wrote it, when, calibration, config and inputs."""
    return {
        "kind": kind,
        "written_by": package_info(),
        "created_utc": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "calibration": None if calibration is None else dict(calibration),
        "config": to_jsonable(config),
        "inputs": [i if isinstance(i, Mapping) else input_record(i) for i in inputs],
        **to_jsonable(extra),
    }


def write_json_atomic(path: str | Path, doc: Any) -> Path:
    """Write JSON to a temporary file beside `path` and rename it into place."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(json.dumps(doc, indent=1) + "\n")
    os.replace(tmp, path)
    return path


def write_manifest(folder: str | Path, record: Mapping[str, Any]) -> Path:
    """Write `folder/manifest.json` holding one record."""
    return write_json_atomic(
        Path(folder) / MANIFEST_NAME, {"manifest_version": MANIFEST_VERSION, **record}
    )


def read_manifest(folder: str | Path) -> dict[str, Any] | None:
    """`folder/manifest.json`, or None when there is none.

    Raises:
        ProvenanceError: the file is not a manifest (not JSON, or another format version).
    """
    path = Path(folder) / MANIFEST_NAME
    if not path.is_file():
        return None
    try:
        doc = json.loads(path.read_text())
    except (ValueError, OSError) as err:
        raise ProvenanceError(
            f"{path}: not a readable manifest ({err}); delete it and start afresh with --no-resume"
        ) from err
    if not isinstance(doc, dict) or doc.get("manifest_version") != MANIFEST_VERSION:
        got = doc.get("manifest_version") if isinstance(doc, dict) else type(doc).__name__
        raise ProvenanceError(
            f"{path}: manifest format {got!r}, expected manifest_version {MANIFEST_VERSION}; "
            "start afresh with --no-resume or use another output folder"
        )
    return doc


def check_owner(folder: str | Path, kind: str, command: str) -> None:
    """Refuse `folder` when its manifest is another command's: a folder belongs to one.

    Raises:
        ProvenanceError: `folder/manifest.json` exists and its `kind` is not `kind`.
    """
    doc = read_manifest(folder)
    if doc is not None and doc.get("kind") != kind:
        raise ProvenanceError(
            f"{folder} holds the outputs of another command ({doc.get('kind')!r}, see its "
            f"{MANIFEST_NAME}); `pipevision {command}` writes only into a folder of its own: "
            "choose another output folder"
        )


@contextmanager
def locked_manifest(folder: str | Path) -> Iterator[dict[str, Any] | None]:
    """Hold an exclusive lock on `folder`'s manifest while reading (and then writing) it."""
    folder = Path(folder)
    with (folder / f".{MANIFEST_NAME}.lock").open("w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        try:
            yield read_manifest(folder)
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)


def _flat(doc: Any, prefix: str = "") -> dict[str, Any]:
    if isinstance(doc, Mapping):
        out: dict[str, Any] = {}
        for k, v in doc.items():
            out.update(_flat(v, f"{prefix}{k}."))
        return out if out or not prefix else {prefix[:-1]: {}}
    return {prefix[:-1]: doc}


def _short(sha: Any) -> str:
    return f"{str(sha)[:12]}.." if sha else "none"


def record_changes(
    old: Mapping[str, Any], new: Mapping[str, Any], ignore_config: Iterable[str] = ()
) -> list[str]:
    """What differs between two records, one readable line per difference ([] when they match).

    Compared: the package version, the calibration hash, every config field not in
    `ignore_config` (dotted names, e.g. "bag.tolerance_s"), and the inputs by file name (size
    and mtime). The git commit and the creation time are recorded, not compared.
    """
    out = []
    v_old, v_new = (r.get("written_by", {}).get("version") for r in (old, new))
    if v_old != v_new:
        out.append(f"pipevision version {v_old} -> {v_new}")
    c_old, c_new = old.get("calibration") or {}, new.get("calibration") or {}
    if c_old.get("sha256") != c_new.get("sha256"):
        where = {k: c.get("path") or c.get("source") for k, c in (("o", c_old), ("n", c_new))}
        out.append(
            f"calibration changed: sha256 {_short(c_old.get('sha256'))} -> "
            f"{_short(c_new.get('sha256'))} ({where['o']} -> {where['n']})"
        )
    skip = tuple(ignore_config)
    f_old, f_new = _flat(old.get("config") or {}), _flat(new.get("config") or {})
    for key in sorted(set(f_old) | set(f_new)):
        if any(key == s or key.startswith(s + ".") for s in skip):
            continue
        a, b = f_old.get(key, "(absent)"), f_new.get(key, "(absent)")
        if a != b:
            out.append(f"config field {key} {a} -> {b}")
    out += _input_changes(old.get("inputs") or [], new.get("inputs") or [])
    return out


def _input_changes(old: list[Mapping[str, Any]], new: list[Mapping[str, Any]]) -> list[str]:
    def by_name(items: list[Mapping[str, Any]]) -> dict[str, Mapping[str, Any]]:
        return {Path(str(i.get("path"))).name: i for i in items}

    o, n = by_name(old), by_name(new)
    out = []
    for name in sorted(set(o) | set(n)):
        if name not in o:
            out.append(f"input {name} is new")
        elif name not in n:
            out.append(f"input {name} was used before and is not given now")
        else:
            a, b = o[name], n[name]
            if a.get("size") != b.get("size"):
                out.append(f"input {name} modified (size {a.get('size')} -> {b.get('size')} bytes)")
            elif None not in (_content(a), _content(b)) and _content(a) != _content(b):
                out.append(
                    f"input {name} has other contents (sampled sha256 {_short(_content(a))} -> "
                    f"{_short(_content(b))}) under the same name and size: another recording?"
                )
            elif a.get("mtime_ns") != b.get("mtime_ns") or a.get("files") != b.get("files"):
                out.append(f"input {name} modified (mtime {_when(a)} -> {_when(b)})")
    return out


def _content(item: Mapping[str, Any]) -> str | None:
    """The content hash of an input record: its own, or one over its files' (a folder's).

    None in records made before content hashes (they are compared by size and mtime only).
    """
    if "files" not in item:
        return item.get("sampled_sha256")
    hashes = [f.get("sampled_sha256") for f in item["files"].values()]
    if None in hashes:
        return None
    return hashlib.sha256("".join(hashes).encode()).hexdigest()


def _when(item: Mapping[str, Any]) -> str:
    t = item.get("mtime_ns")
    if not isinstance(t, int):
        return "unknown"
    return datetime.datetime.fromtimestamp(t / 1e9, datetime.UTC).isoformat(timespec="seconds")
