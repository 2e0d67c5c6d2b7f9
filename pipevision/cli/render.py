"""`pipevision render`: one synthetic underwater stereo pair with its truth."""

from __future__ import annotations

import argparse

from pipevision.cli import args as types


def add(sub: argparse._SubParsersAction) -> None:
    """Declare `render`."""
    p = sub.add_parser("render", help="render one synthetic underwater stereo pair with its truth")
    p.add_argument(
        "--condition",
        default="clear",
        choices=types.WATERS,
        metavar="NAME",
        help="water condition: " + types.WATER_NAMES,
    )
    p.add_argument("--seed", type=types.seed, default=0, help="seed of the scene and the noise")
    p.add_argument("--calib", default=None, help="calibration folder (default: calib/sim)")
    p.add_argument("--binning", type=int, default=1, choices=(1, 2), help="2 for 2x2 binning")
    p.add_argument("--out", type=types.out_dir, required=True, help="output folder (created)")
    p.set_defaults(run=run, parser=p)


def run(args: argparse.Namespace) -> int:
    """Render and write the pair; print the folder."""
    from pipevision.sim.render.files import render_to_folder

    out = render_to_folder(
        args.out, condition=args.condition, seed=args.seed, calib=args.calib, binning=args.binning
    )
    print(out)
    return 0
