"""Write calib/sim_port: the simulated rig as it really is, two lenses behind flat ports.

The lenses (calibrated in air, `calib/sim_port/air/`) have in-air focal lengths of the
in-water ones of calib/sim divided by the water's index, so the images cover about the same
view; each sits 2.5-3 cm behind a 10 mm acrylic port (n 1.49) into water (n 1.335), the ports
tilted by about 1 degree. `housing.yaml` holds that truth; `left.yaml`/`right.yaml` the best
in-water pinhole approximation (`pinhole_approximation`: plumb_bob fitted to exact corners of
20 board views at 0.7-2 m), which is what the 2D edge stage runs on and what a pinhole user has.

    .venv/bin/python tools/make_sim_port.py        # rewrite calib/sim_port
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from pipevision.calib_files import load_stereo, save_stereo
from pipevision.calib_files.housing import save_housing
from pipevision.calibration.port_views import pinhole_approximation
from pipevision.camera import CameraModel
from pipevision.housing import FlatPort, RefractiveCamera, RefractiveRig

REPO = Path(__file__).resolve().parent.parent
DEFAULT_OUT = REPO / "calib" / "sim_port"
N_WATER = 1.335


def sim_port_rig() -> RefractiveRig:
    """The ported rig: calib/sim's geometry, in-air lenses, ports 3.0 and 2.5 cm out."""
    water = load_stereo(REPO / "calib" / "sim")
    lenses = []
    for cam, D in ((water.left, [-0.052, 0.021, 0.0004, -0.0003, 0.0]),
                   (water.right, [-0.048, 0.019, -0.0002, 0.0005, 0.0])):  # fmt: skip
        K = cam.K.copy()
        K[0, 0] /= N_WATER
        K[1, 1] /= N_WATER
        lenses.append(CameraModel(cam.width, cam.height, K, D, "plumb_bob", cam.name))
    left = RefractiveCamera(lenses[0], FlatPort(0.030, [0.012, -0.015, 1.0], 0.010, 1.49, N_WATER))
    right = RefractiveCamera(lenses[1], FlatPort(0.025, [-0.01, 0.008, 1.0], 0.010, 1.49, N_WATER))
    return RefractiveRig(left, right, water.T_right_left)


def main() -> None:
    """Write housing.yaml, the pinhole approximation and the in-air calibration."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT)
    args = ap.parse_args()
    housing = sim_port_rig()
    args.out.mkdir(parents=True, exist_ok=True)
    save_housing(housing, args.out / "housing.yaml")
    save_stereo(housing.lens_rig(), args.out / "air")
    approx = pinhole_approximation(housing)
    save_stereo(approx, args.out)
    lc, rc = approx.left, approx.right
    print(f"wrote {args.out}: pinhole approximation fx {lc.fx:.1f} / {rc.fx:.1f} px, "
          f"k1 {lc.D[0]:.4f} / {rc.D[0]:.4f}, baseline {approx.baseline:.4f} m "
          f"(true {np.linalg.norm(housing.T_right_left[:3, 3]):.4f} m)")  # fmt: skip


if __name__ == "__main__":
    main()
