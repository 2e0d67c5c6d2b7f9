"""Write calib/sim: the default calibration of the simulated stereo rig.

Two 1292x964 AVT Mako G125-like cameras behind flat ports, in-water focal length ~1150 px,
plumb_bob distortion, 0.28 m baseline with a small relative rotation. Deterministic: the
committed files are this script's output (`--check` verifies that).

    .venv/bin/python tools/make_sim_calib.py            # rewrite calib/sim
    .venv/bin/python tools/make_sim_calib.py --check    # exit 1 if calib/sim differs
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from pipevision.calib_files import save_kalibr, save_stereo
from pipevision.camera import CameraModel
from pipevision.stereo import StereoRig
from pipevision.transforms import make_T

DEFAULT_OUT = Path(__file__).resolve().parent.parent / "calib" / "sim"
FILES = ("left.yaml", "right.yaml", "camchain.yaml")


def sim_rig() -> StereoRig:
    """The simulated rig: the right camera sits 0.28 m along the left camera's x axis."""
    left = CameraModel(
        1292,
        964,
        np.array([[1150.0, 0.0, 648.4], [0.0, 1149.2, 479.1], [0.0, 0.0, 1.0]]),
        np.array([-0.085, 0.062, 0.0004, -0.0003, 0.0]),
        "plumb_bob",
        "left",
    )
    right = CameraModel(
        1292,
        964,
        np.array([[1152.3, 0.0, 641.7], [0.0, 1151.6, 484.6], [0.0, 0.0, 1.0]]),
        np.array([-0.079, 0.055, -0.0002, 0.0005, 0.0]),
        "plumb_bob",
        "right",
    )
    R_right_left = Rotation.from_rotvec([0.004, -0.006, 0.002]).as_matrix()
    c_left = np.array([0.28, 0.002, -0.0015])  # right camera centre in the left frame [m]
    return StereoRig(left, right, make_T(R_right_left, -R_right_left @ c_left))


def write(out: Path) -> None:
    rig = sim_rig()
    save_stereo(rig, out)
    save_kalibr(rig, out / "camchain.yaml")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help="output folder")
    parser.add_argument("--check", action="store_true", help="compare, do not write")
    args = parser.parse_args(argv)
    if not args.check:
        write(args.out)
        print(f"wrote {', '.join(FILES)} to {args.out}")
        return 0
    with tempfile.TemporaryDirectory() as tmp:
        write(Path(tmp))
        stale = [
            f
            for f in FILES
            if not (args.out / f).is_file()
            or (args.out / f).read_bytes() != (Path(tmp) / f).read_bytes()
        ]
    if stale:
        print(f"{args.out}: {', '.join(stale)} differ from tools/make_sim_calib.py's output")
        return 1
    print(f"{args.out} is up to date")
    return 0


if __name__ == "__main__":
    sys.exit(main())
