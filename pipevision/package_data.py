"""Files that ship inside the package, found wherever it is installed (importlib.resources).

- `SIM_CALIB`: the simulated stereo rig (ROS left.yaml + right.yaml and a Kalibr camchain.yaml,
  1292x964) the renderer, the demo and the examples use;
- `SIM_PORT_CALIB`: the same lenses behind flat ports (housing.yaml, and `air/` for the lenses
  calibrated in air);
- `UVMS_URDF`: the MARIS-like vehicle-manipulator model.

The repository's `calib/` and `data/` point at these (symbolic links), so commands run from a
checkout may name them either way.
"""

from __future__ import annotations

from importlib.resources import files
from pathlib import Path


def packaged(*parts: str) -> Path:
    """The path of a file or folder under the package's `data/`."""
    return Path(str(files("pipevision").joinpath("data", *parts)))


SIM_CALIB = packaged("calib", "sim")
SIM_PORT_CALIB = packaged("calib", "sim_port")
UVMS_URDF = packaged("maris_uvms.urdf")
