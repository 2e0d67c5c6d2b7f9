"""System extrinsics: where the left camera sits on the vehicle and relative to the arm base."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pipevision.calib_files._fields import (
    check_transform,
    read_yaml,
    require,
    transform_rows,
    write_yaml,
)


@dataclass(frozen=True)
class SystemExtrinsics:
    """Where the left camera sits on the vehicle and relative to the arm base."""

    T_vehicle_cam: np.ndarray  # (4, 4) maps `cam` points into the vehicle frame
    T_base_cam: np.ndarray  # (4, 4) maps `cam` points into the arm base frame

    def __post_init__(self) -> None:
        for name in ("T_vehicle_cam", "T_base_cam"):
            T = check_transform(getattr(self, name), "SystemExtrinsics", name).copy()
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
    write_yaml(path, doc, _SYSTEM_HEADER)


def load_system_extrinsics(path: str | Path) -> SystemExtrinsics:
    """Read the system extrinsics YAML written by save_system_extrinsics."""
    path = Path(path)
    doc = read_yaml(path)
    Ts = {
        name: transform_rows(require(doc, name, path, "a 4x4 list of rows"), path, name)
        for name in ("T_vehicle_cam", "T_base_cam")
    }
    return SystemExtrinsics(**Ts)


SYSTEM_EXTRINSICS_FILE = "system_extrinsics.yaml"  # its name in a calibration folder


def find_system_extrinsics(folder: str | Path) -> SystemExtrinsics | None:
    """The system extrinsics saved in a calibration folder, or None when it has none."""
    path = Path(folder) / SYSTEM_EXTRINSICS_FILE
    return load_system_extrinsics(path) if path.is_file() else None
