"""Files a user names: what is wrong with a path, and reading a YAML file with one clear error.

Settings files (`--config`), calibration files and joint-state files all come through here, so a
folder, a symbolic-link loop, a permission problem, a PNG or a binary file passed where YAML is
expected gets a sentence saying what the path is, in the caller's error class, never a
UnicodeDecodeError from deep inside PyYAML.
"""

from __future__ import annotations

import errno
import os
from pathlib import Path
from typing import Any

import yaml

from pipevision.errors import OutputError, PipevisionError

_BASE_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)  # libyaml's when PyYAML has it


class _SafeLoader(_BASE_LOADER):  # type: ignore[misc, valid-type]
    """The safe loader, refusing a mapping that holds one key twice.

    YAML itself lets the last one win without a word (`radius_m: 0.05`, then `radius_m: 50`).
    """

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict:
        seen: set = set()
        for key_node, _ in node.value:
            if key_node.tag == "tag:yaml.org,2002:merge":
                continue
            key = self.construct_object(key_node, deep=deep)
            try:
                twice = key in seen
                seen.add(key)
            except TypeError:  # an unhashable key: the base class names it
                break
            if twice:
                raise yaml.constructor.ConstructorError(
                    None, None, f"the key {key!r} is given twice", key_node.start_mark
                )
        return super().construct_mapping(node, deep=deep)


ROS1_MAGIC = b"#ROSBAG V2.0"
MCAP_MAGIC = b"\x89MCAP0\r\n"
SQLITE_MAGIC = b"SQLite format 3\x00"
#: the first bytes of the file formats a user may give where another is expected
FILE_MAGICS = (
    (ROS1_MAGIC, "a ROS 1 bag"),
    (MCAP_MAGIC, "an mcap file"),
    (SQLITE_MAGIC, "an SQLite database"),
    (b"\x89PNG\r\n\x1a\n", "a PNG image"),
    (b"\xff\xd8\xff", "a JPEG image"),
    (b"II*\x00", "a TIFF image"),
    (b"MM\x00*", "a TIFF image"),
    (b"BM", "a BMP image"),
    (b"PK\x03\x04", "a zip archive"),
    (b"\x1f\x8b", "a gzip file"),
    (b"BZh", "a bzip2 file"),
    (b"\xfd7zXZ\x00", "an xz file"),
    (b"\x28\xb5\x2f\xfd", "a zstd file"),
)


def file_kind(head: bytes) -> str | None:
    """What a file is by its first bytes ("a PNG image", ...), None for none of FILE_MAGICS."""
    return next((what for magic, what in FILE_MAGICS if head.startswith(magic)), None)


def link_loop(path: Path) -> bool:
    """True when `path` is a symbolic link that leads back to itself."""
    if not path.is_symlink() or path.exists():
        return False
    try:
        path.resolve(strict=True)
    except RuntimeError:  # Python < 3.13 reports a loop so
        return True
    except OSError as err:
        return err.errno == errno.ELOOP
    return False


def kernel_filesystem(folder: Path) -> bool:
    """True under /proc, /sys and /dev, where a root user passes os.access but cannot create."""
    resolved = folder.resolve()
    return any(
        resolved == Path(p) or Path(p) in resolved.parents for p in ("/proc", "/sys", "/dev")
    )


def write_problem(folder: Path, path: Path | None = None) -> str | None:
    """Why nothing can be written in the existing `folder` (or over its file `path`), or None."""
    if not os.access(folder, os.W_OK) or (
        path is not None and path.exists() and not os.access(path, os.W_OK)
    ):
        return f"{folder} is not writable"
    if kernel_filesystem(folder):
        return f"{folder} is a kernel file system, not a place for files"
    return None


def path_problem(path: Path) -> str | None:
    """Why `path` is not a readable regular file (a few words), or None when it is one."""
    if link_loop(path):
        return "is a symbolic link that leads back to itself (a loop)"
    if path.is_symlink() and not path.exists():
        return "is a symbolic link to a file that does not exist"
    if not path.exists():
        return "file not found"
    if path.is_dir():
        return "is a folder, not a file"
    if not path.is_file():
        return "is not a regular file"
    return None


def read_text_file(
    path: str | Path,
    error: type[PipevisionError],
    what: str,
    hint: str = "pass an existing text file",
) -> str:
    """The text of `path` (UTF-8, a byte-order mark dropped).

    Args:
        path: the file the user named.
        error: the error class to raise (ConfigError, CalibrationError, ...).
        what: what the file should be, for the message ("config file", "calibration file").
        hint: the mend when the path is no file at all.

    Raises:
        error: the path is missing, a folder, a link loop, unreadable or binary.
    """
    p = Path(path)
    problem = path_problem(p)
    if problem is not None:
        raise error(f"{what} {p}: {problem}; {hint}")
    try:
        data = p.read_bytes()
    except OSError as err:
        raise error(f"{what} {p}: cannot be read ({err.strerror or err})") from err
    bad: UnicodeDecodeError | None = None
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as err:
        text, bad = "", err
    if bad is not None or "\x00" in text:
        # named by its first bytes only once it is not text: "BM..." may begin a YAML file
        kind = file_kind(data)
        if kind is not None:
            raise error(f"{what} {p}: is {kind}, not a text file")
        if bad is not None:
            raise error(
                f"{what} {p}: not a text file (byte {bad.start} is not UTF-8); pass a text file"
            ) from bad
        raise error(f"{what} {p}: holds NUL bytes, so it is binary, not a text file")
    return text


def read_yaml_file(
    path: str | Path,
    error: type[PipevisionError],
    what: str,
    hint: str = "pass an existing YAML file",
) -> Any:
    """The YAML document in `path` (None for an empty file); errors as `read_text_file`'s.

    Raises:
        error: the path is no readable text file (`read_text_file`), or not YAML.
    """
    text = read_text_file(path, error, what, hint)
    try:
        return yaml.load(text, Loader=_SafeLoader)
    # PyYAML raises ValueError for impossible dates (2001-13-45) and RecursionError for deep
    # nesting, besides its own YAMLError
    except (yaml.YAMLError, ValueError, OverflowError, RecursionError) as err:
        raise error(f"{what} {path}: not valid YAML: {err}") from err


def check_output_file(path: Path, flag: str, hint: str) -> None:
    """OutputError (naming `flag`, suggesting `hint`) unless a file can be written at `path`."""
    folder = path.parent
    while not folder.exists() and folder != folder.parent:
        folder = folder.parent
    why = None
    if path.is_dir():
        why = "it is a folder"
    elif not folder.is_dir():
        why = f"{folder} is a file, not a folder"
    else:
        why = write_problem(folder, path)
    if why is not None:
        raise OutputError(f"{flag} {path}: cannot write there ({why}); pass {hint}")
