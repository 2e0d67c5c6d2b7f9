"""Write a small stereo bag rendered by the synthetic renderer, with its truth beside it.

    .venv/bin/python tools/make_sample_bag.py out/sample.bag --n 20               # ROS 1
    .venv/bin/python tools/make_sample_bag.py out/sample_mcap --fmt mcap --image compressed

Topics: /stereo/{left,right}/image_raw (or .../image_raw/compressed), /stereo/*/camera_info,
/joint_states (arm_joint_1..7), /imu/data (vehicle axes, x fwd, y stbd, z down). The truth is in
`<bag>.truth.jsonl` (one line per pair: stamp_ns, T_cam_pipe, axis, ends, gravity_cam).
"""

from __future__ import annotations

import argparse
import sys

from pipevision.errors import PipevisionError
from pipevision.io.bags.writer import BAG_FORMATS, ENCODINGS, truth_path
from pipevision.sim.render.render_source import make_sample_bag


def main(argv: list[str] | None = None) -> int:
    """Parse the arguments and write the bag."""
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("out", help=".bag file (ros1) or ROS 2 bag folder; must not exist")
    p.add_argument("--n", type=int, default=10, help="stereo pairs (10)")
    p.add_argument("--fmt", default="ros1", choices=BAG_FORMATS)
    p.add_argument("--image", default="raw", choices=("raw", "compressed"))
    p.add_argument(
        "--encoding", default="bgr8", help=f"raw: {', '.join(ENCODINGS)}; compressed: jpeg, png"
    )
    p.add_argument("--scale", type=float, default=0.25, help="image scale of calib/sim (0.25)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--condition", default="clear")
    args = p.parse_args(argv)
    try:
        bag = make_sample_bag(
            args.out,
            args.n,
            fmt=args.fmt,
            image=args.image,
            encoding=args.encoding,
            seed=args.seed,
            scale=args.scale,
            condition=args.condition,
        )
    except PipevisionError as err:
        print(f"make_sample_bag: error: {err}", file=sys.stderr)
        return err.exit_code
    print(f"{bag}  (truth: {truth_path(bag)})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
