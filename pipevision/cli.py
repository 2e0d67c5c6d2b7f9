"""The `pipevision` command: argument parsing only; the work is done by library functions.

Each subcommand has an `_add_<name>` function that declares its arguments and a
`_run_<name>` function that calls the library and prints the result.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from pipevision.errors import PipevisionError


def _add_render(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("render", help="render one synthetic underwater stereo pair with its truth")
    p.add_argument("--condition", default="clear", help="clear, night, slightly_turbid, very_turbid")
    p.add_argument("--seed", type=int, default=0, help="seed of the scene and the sensor noise")
    p.add_argument("--calib", default=None, help="calibration folder (default: calib/sim)")
    p.add_argument("--binning", type=int, default=1, choices=(1, 2), help="2 for 2x2 binning")
    p.add_argument("--out", required=True, help="output folder (created)")
    p.set_defaults(run=_run_render)


def _run_render(args: argparse.Namespace) -> int:
    from pipevision.sim.render_cli import render_to_folder

    out = render_to_folder(
        args.out, condition=args.condition, seed=args.seed, calib=args.calib, binning=args.binning
    )
    print(out)
    return 0


def _add_demo(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("demo", help="run the default synthetic scenario")
    p.add_argument("--out", default="out/demo", help="output folder (created)")
    p.set_defaults(run=_run_demo)


def _run_demo(args: argparse.Namespace) -> int:
    from pipevision.sim.render_cli import render_demo

    print(render_demo(args.out))
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the `pipevision` command, with every subcommand."""
    parser = argparse.ArgumentParser(
        prog="pipevision",
        description="Stereo vision and task-priority control for underwater pipe grasping.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for add in (_add_render, _add_demo):
        add(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the `pipevision` command; returns the process exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if not hasattr(args, "run"):
        parser.print_help()
        return 2
    try:
        return int(args.run(args))
    except PipevisionError as err:
        print(f"pipevision {args.command}: error: {err}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"pipevision {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
