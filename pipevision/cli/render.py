"""`pipevision render`: one synthetic underwater stereo pair with its truth."""

from __future__ import annotations

import argparse

from pipevision.cli import args as types

# The names the flags take, written here so that building the parser imports no renderer module
# (tests/test_render_cli.py holds them equal to materials.PIPE_COLOURS, PIPE_MATERIALS and
# scene.FLOOR_KINDS).
PIPE_COLOURS = ("yellow", "orange", "grey", "white", "black", "green", "red", "blue")
PIPE_MATERIALS = ("matte", "gloss", "faded", "fouled")
FLOOR_KINDS = ("tiles", "sand", "ripples")


def _how_many(text: str) -> int:
    """Type: a whole number >= 0 (objects to place)."""
    try:
        x = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if x < 0:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 0, got {text!r}")
    return x


def add(sub: argparse._SubParsersAction) -> None:
    """Declare `render`."""
    p = sub.add_parser("render", help="render one synthetic underwater stereo pair with its truth")
    types.add_water(p)
    p.add_argument("--seed", type=types.seed, default=0, help="seed of the scene and the noise")
    p.add_argument("--calib", default=None, help="calibration folder (default: calib/sim)")
    p.add_argument("--binning", type=int, default=1, choices=(1, 2), help="2 for 2x2 binning")
    p.add_argument(
        "--pipe-colour",
        default="yellow",
        choices=PIPE_COLOURS,
        metavar="NAME",
        help="the pipe's paint or plastic: " + ", ".join(PIPE_COLOURS) + " (yellow: MARIS')",
    )
    p.add_argument(
        "--pipe-material",
        default="matte",
        choices=PIPE_MATERIALS,
        metavar="NAME",
        help="the pipe's finish: matte, gloss (a highlight), faded (chalked paint in patches) "
        "or fouled (grown over in patches)",
    )
    p.add_argument(
        "--floor",
        default="tiles",
        choices=FLOOR_KINDS,
        metavar="KIND",
        help="the floor: tiles (a pool), sand (flat) or ripples (sand ripples in relief)",
    )
    p.add_argument("--no-pipe", action="store_true", help="the same scene without its pipe")
    p.add_argument(
        "--rocks", type=_how_many, default=0, metavar="N", help="rocks on the floor in view"
    )
    p.add_argument(
        "--cables",
        type=_how_many,
        default=0,
        metavar="N",
        help="cables and ropes on the floor in view",
    )
    p.add_argument(
        "--parts",
        type=_how_many,
        default=0,
        metavar="N",
        help="vehicle parts (boxes) on the floor in view",
    )
    p.add_argument("--out", type=types.out_dir, required=True, help="output folder (created)")
    p.set_defaults(run=run, parser=p)


def run(args: argparse.Namespace) -> int:
    """Render and write the pair; print the folder."""
    from pipevision.sim.render.files import render_to_folder
    from pipevision.sim.render.scenario import ScenarioConfig

    cfg = ScenarioConfig(
        floor_kind=args.floor,
        pipe_colour=args.pipe_colour,
        pipe_material=args.pipe_material,
        with_pipe=not args.no_pipe,
        rocks=args.rocks,
        cables=args.cables,
        parts=args.parts,
    )
    out = render_to_folder(
        args.out,
        condition=args.water,
        seed=args.seed,
        calib=args.calib,
        binning=args.binning,
        cfg=cfg,
    )
    print(out)
    return 0
