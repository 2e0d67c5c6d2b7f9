"""Table I revisited: the two findings that differ from the paper, with one parameter changed.

- `clearance`: `no_dvl_no_compensation` with the pipe CLEARANCE m above the floor (default
  scene: 0.03 m; the paper: "floating a few centimeters from the floor"). With the open fingers
  reaching about the pipe's bottom, the floor margin of the grasp is the clearance plus the
  1 cm the floor-contact test allows; this shows whether the no-DVL trials then grasp or still
  fail to converge (grasp_timeout), as the paper describes.
- `gyro`: `dvl_filtered_compensation` and `dvl_unfiltered_compensation` with white gyro noise
  GYRO rad/s per axis (default 0.02): whether the 50 rad/s filter starts to matter for grasps.

Each variant's conditions are renamed (NAME_clearance6cm, NAME_gyro0.06) so the CSV says what
ran. Same trials as `sim campaign` (seeds SEED..SEED+N-1, truth perception, 162x120, ended at
the grasp).

Usage: .venv/bin/python tools/table1_sensitivity.py clearance|gyro --value X [--n 8]
           [--seed 0] [--workers 1] [--vision-rate 10] --out DIR
"""

from __future__ import annotations

import argparse
import dataclasses
import sys

from pipevision.mission.conditions import mission_condition
from pipevision.mission.trial import ScenarioRanges, TrialConfig, TrialResult
from pipevision.runs.campaign import run_campaign


def main(argv: list[str] | None = None) -> int:
    """Run the variant's campaign and print its table."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("variant", choices=("clearance", "gyro"))
    p.add_argument("--value", type=float, required=True, help="clearance [m] or gyro [rad/s]")
    p.add_argument("--n", type=int, default=8)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--workers", type=int, default=1)
    p.add_argument("--vision-rate", type=float, default=10.0)
    p.add_argument("--out", required=True)
    a = p.parse_args(argv)
    base = TrialConfig(image_scale=0.125, vision_rate_hz=a.vision_rate, end_at_grasp=True)
    if a.variant == "clearance":
        config = dataclasses.replace(base, scenario=ScenarioRanges(clearance_m=a.value))
        tag = f"clearance{a.value * 100:g}cm"
        names = ["no_dvl_no_compensation"]
    else:
        config = dataclasses.replace(base, gyro_noise_std_rad_s=a.value)
        tag = f"gyro{a.value:g}"
        names = ["dvl_filtered_compensation", "dvl_unfiltered_compensation"]
    conds = [dataclasses.replace(mission_condition(c), name=f"{c}_{tag}") for c in names]

    def progress(i: int, n: int, r: TrialResult) -> None:
        print(f"[{i}/{n}] {r.condition} seed {r.seed}: {r.summary()}", flush=True)

    out = run_campaign(a.out, conds, a.n, a.seed, a.workers, config, progress)
    print(out.table)
    print(f"wall {out.wall_s / 60:.1f} min; {out.csv_path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
