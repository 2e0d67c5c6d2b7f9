"""What a path given as a bag really is, from its first bytes, and what to tell the user.

rosbags picks the reader by the name (a `.bag` suffix is ROS 1, anything else ROS 2), so a ROS 2
folder named `x.bag` or a ROS 1 bag named `x.mcap` fails with a message about file magic. A PNG,
an empty folder or a folder of images fails the same way, and all of them used to get the advice
for a truncated recording. `bag_kind` reads the first bytes; `why_not_a_bag` turns the kind into
the one sentence the user needs, or None when the path looks like a bag that should open.
"""

from __future__ import annotations

import os
from pathlib import Path

from pipevision.user_files import MCAP_MAGIC, ROS1_MAGIC, SQLITE_MAGIC, file_kind, link_loop

_REPAIR = {
    "ros1": "`rosbag reindex` repairs a ROS 1 bag cut short",
    "mcap": "`mcap recover` repairs an mcap file cut short",
    "sqlite": "`ros2 bag reindex` rebuilds a ROS 2 folder's metadata",
}


def bag_kind(path: Path) -> str:
    """What `path` is, from its name and first bytes.

    One of ros1, mcap, sqlite (a file), ros2-folder, folder, empty-folder, missing, loop,
    dangling, unreadable, or "other:<what it is>" for a file of some other format.
    """
    if path.is_symlink() and not path.exists():
        return "loop" if link_loop(path) else "dangling"
    if not path.exists():
        return "missing"
    if path.is_dir():
        if (path / "metadata.yaml").is_file():
            return "ros2-folder"
        try:
            return "folder" if any(path.iterdir()) else "empty-folder"
        except OSError:
            return "unreadable"
    try:
        with path.open("rb") as f:
            head = f.read(16)
    except OSError:
        return "unreadable"
    for magic, kind in ((ROS1_MAGIC, "ros1"), (MCAP_MAGIC, "mcap"), (SQLITE_MAGIC, "sqlite")):
        if head.startswith(magic):
            return kind
    what = file_kind(head)
    if what is not None:
        return f"other:{what}"
    if head and all(32 <= b < 127 or b in b"\t\r\n" for b in head):
        return "other:a text file"
    return "other:a file of unknown format"


def why_not_a_bag(path: Path) -> str | None:
    """Why `path` cannot be opened as a bag (one sentence, with the mend), or None if it may."""
    kind = bag_kind(path)
    suffix = path.suffix.lower()
    if kind == "missing":
        return f"{path}: bag not found; check the path"
    if kind == "loop":
        return f"{path}: a symbolic link that leads back to itself (a loop); point it at the bag"
    if kind == "dangling":
        return f"{path}: a symbolic link to {os.readlink(path)}, which does not exist"
    if kind == "unreadable":
        return f"{path}: cannot be read (permission denied?); check its owner and rights"
    if kind == "empty-folder":
        return f"{path}: an empty folder, not a bag; pass a ROS 1 .bag file or a ROS 2 bag folder"
    if kind == "folder":
        inside = {p.suffix.lower() for p in path.iterdir()}
        if inside & {".db3", ".mcap"}:
            return (
                f"{path}: a ROS 2 bag folder without metadata.yaml; recreate it with "
                f"`ros2 bag reindex {path}`, then pass the folder again"
            )
        return (
            f"{path}: a folder without metadata.yaml, so not a ROS 2 bag; pass a ROS 1 .bag "
            "file or a ROS 2 bag folder (metadata.yaml + .db3/.mcap)"
        )
    if kind == "ros2-folder" and suffix == ".bag":
        return (
            f"{path}: a ROS 2 bag folder named like a ROS 1 bag (.bag); rosbags chooses the "
            f"format by the name: rename the folder without .bag (e.g. {path.with_suffix('')})"
        )
    if kind == "ros1" and suffix != ".bag":
        return (
            f"{path}: a ROS 1 bag (its first bytes say so) named {suffix or 'without .bag'}; "
            f"rosbags chooses the format by the name: rename it to {path.with_suffix('.bag')}"
        )
    if kind in ("mcap", "sqlite") and suffix == ".bag":
        right = ".mcap" if kind == "mcap" else ".db3"
        return (
            f"{path}: a ROS 2 {right} file (its first bytes say so) named .bag; rosbags "
            f"chooses the format by the name: rename it to {path.with_suffix(right)}"
        )
    if kind.startswith("other:"):
        return (
            f"{path}: {kind[6:]}, not a bag; pass a ROS 1 .bag file or a ROS 2 bag folder "
            "(metadata.yaml + .db3/.mcap)"
        )
    return None


def repair_hint(path: Path) -> str:
    """The repair tool for a bag of `path`'s kind that exists but does not open (cut short)."""
    kind = bag_kind(path)
    if kind == "ros2-folder":
        files = {p.suffix.lower() for p in path.iterdir()}
        kind = "mcap" if ".mcap" in files else "sqlite"
    return _REPAIR.get(kind, "record it again")
