"""Argument types of the `pipevision` command: every value is checked where it enters.

Each type is a callable for argparse's `type=`; a wrong value raises
`argparse.ArgumentTypeError`, which argparse prints as `argument --flag: MESSAGE` with exit 2.
Vector-valued options are in `pipevision.cli.vectors`.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

from pipevision.errors import ConfigError

_N = TypeVar("_N", int, float)

# The names a --condition flag takes: a mission condition (Table I: sensors, water, start; the
# keys of mission.conditions.MISSION_CONDITIONS) or a water condition (the renderer's, of
# sim.render.water.WATERS). Written here so that building the parser imports neither
# package (tests/test_cli_voice.py holds them equal to the registries).
MISSION_CONDITIONS = (
    "bad_visibility_manual",
    "no_dvl_no_compensation",
    "dvl_filtered_compensation",
    "dvl_unfiltered_compensation",
)
WATERS = ("clear", "night", "slightly_turbid", "very_turbid")
MISSION_NAMES = ", ".join(MISSION_CONDITIONS)
WATER_NAMES = ", ".join(WATERS)


def _number(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None


def _integer(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None


def _require(ok: bool, expected: str, text: str) -> None:
    if not ok:
        raise argparse.ArgumentTypeError(f"expected {expected}, got {text!r}")


def positive(text: str) -> float:
    """Type: a finite number > 0."""
    x = _number(text)
    _require(math.isfinite(x) and x > 0, "a finite number > 0", text)
    return x


def positive_or_fit(text: str) -> float | str:
    """Type: a finite number > 0, or the word 'fit' (estimate it)."""
    if text.strip().lower() == "fit":
        return "fit"
    try:
        return positive(text)
    except argparse.ArgumentTypeError:
        raise argparse.ArgumentTypeError(
            f"expected a finite number > 0 or 'fit', got {text!r}"
        ) from None


def non_negative(text: str) -> float:
    """Type: a finite number >= 0."""
    x = _number(text)
    _require(math.isfinite(x) and x >= 0, "a finite number >= 0", text)
    return x


def at_most(kind: Callable[[str], _N], limit: float, why: str) -> Callable[[str], _N]:
    """Type: a value of `kind` no larger than `limit` (`why`: what a larger one would mean)."""

    def parse(text: str) -> _N:
        x = kind(text)
        _require(x <= limit, f"at most {limit:g} ({why})", text)
        return x

    parse.__name__ = kind.__name__  # argparse names the type by it in some messages
    return parse


def seed(text: str) -> int:
    """Type: a random seed, a whole number >= 0 (numpy refuses negative seeds)."""
    x = _integer(text)
    _require(x >= 0, "a seed >= 0", text)
    return x


def count(text: str) -> int:
    """Type: a whole number >= 1 (frames, trials, workers, views, pixels)."""
    x = _integer(text)
    _require(x >= 1, "a whole number >= 1", text)
    return x


def port(text: str) -> int:
    """Type: a TCP port, 1-65535."""
    x = _integer(text)
    _require(1 <= x <= 65535, "a port in 1-65535", text)
    return x


def image_scale(text: str) -> float:
    """Type: an image scale of the 1292x964 cameras, 0.05-2 (1: full size; 0.05: 65x48)."""
    x = _number(text)
    _require(
        0.05 <= x <= 2.0, "an image scale in 0.05-2 of 1292x964 (1: full size, 0.5: 646x482)", text
    )
    return x


def image_file(text: str) -> str:
    """Type: an image file to write, FILE.png or FILE.jpg (not an existing folder)."""
    _require(
        Path(text).suffix.lower() in (".png", ".jpg", ".jpeg") and not Path(text).is_dir(),
        "an image file to write, FILE.png or FILE.jpg",
        text,
    )
    return text


def web_port(text: str) -> int:
    """Type: a web viewer's TCP port, 1-65534 (its gRPC server takes the next one)."""
    x = _integer(text)
    _require(1 <= x <= 65534, "a port in 1-65534 (the gRPC server takes the next port)", text)
    return x


def bit_depth(text: str) -> int:
    """Type: the bits per sample actually used in 16-bit images (8-16, e.g. 12)."""
    x = _integer(text)
    _require(8 <= x <= 16, "a bit depth in 8-16 (e.g. 12)", text)
    return x


def endpoint(text: str) -> str:
    """Type: a ZeroMQ endpoint to bind (tcp://HOST:PORT with PORT 1-65535 or *, ipc://PATH)."""
    from pipevision.io.stream.endpoints import check_endpoint

    try:
        return check_endpoint(text)
    except ConfigError as err:
        raise argparse.ArgumentTypeError(str(err)) from None


def scheduler_address(text: str) -> str:
    """Type: a Dask scheduler address, tcp://HOST:PORT (PORT 1-65535)."""
    from pipevision.runs.cluster import check_address  # imports distributed: only when it is needed

    try:
        return check_address(text)
    except ConfigError as err:
        raise argparse.ArgumentTypeError(str(err)) from None


def connect_endpoint(text: str) -> str:
    """Type: a ZeroMQ endpoint to connect to (tcp://HOST:PORT with a real host and port, ipc://PATH).

    A publisher's `*` (any interface, a free port) is for binding: a subscriber must name the
    endpoint the publisher printed.
    """
    checked = endpoint(text)
    if checked.startswith("tcp://"):
        host, _, port = checked[len("tcp://") :].rpartition(":")
        if port == "*" or host == "*":
            raise argparse.ArgumentTypeError(
                f"{text!r}: '*' is for binding; to connect, give the publisher's host and port "
                "as it printed them, e.g. tcp://127.0.0.1:5556"
            )
    return checked


def out_dir(text: str) -> str:
    """Type: an output folder: it may exist as a folder, it must not be a file."""
    if not text.strip():
        raise argparse.ArgumentTypeError("expected a folder name, got an empty one")
    path = Path(text)
    if path.exists() and not path.is_dir():
        raise argparse.ArgumentTypeError(
            f"{text!r} is an existing file; expected a folder (created if missing): "
            "pass a new folder name"
        )
    for parent in path.absolute().parents:
        if parent.exists():
            if not parent.is_dir():
                raise argparse.ArgumentTypeError(
                    f"{text!r}: {parent} is a file, so the folder cannot be created"
                )
            from pipevision.user_files import write_problem  # (yaml: not for --help)

            if not path.exists() and write_problem(parent) is not None:
                raise argparse.ArgumentTypeError(
                    f"{text!r}: the folder cannot be created in {parent} (not writable); pass "
                    "a folder in a writable place"
                )
            break
    return text


def board_pattern(text: str) -> str:
    """Type: a checkerboard's inner corners, COLSxROWS with both >= 2 (e.g. 9x6)."""
    cols, x, rows = text.lower().partition("x")
    if not (x and cols.isdigit() and rows.isdigit() and int(cols) >= 2 and int(rows) >= 2):
        raise argparse.ArgumentTypeError(
            f"expected the inner corners as COLSxROWS, both >= 2, e.g. 9x6; got {text!r}"
        )
    return text


def rerun_target(text: str) -> str:
    """Type: where rerun logs go: FILE.rrd, 'web', or a viewer URL (rerun+http://...)."""
    if not (text.endswith(".rrd") or text == "web" or text.startswith("rerun")):
        raise argparse.ArgumentTypeError(
            f"expected FILE.rrd, 'web' or a rerun+http:// viewer URL, got {text!r}"
        )
    return text


def overlay_rows(text: str) -> str:
    """Type: which rows process-bag draws (`runs.overlay.OVERLAY_ROWS`): misses, all, every:N."""
    from pipevision.runs.overlay import parse_overlay_rows

    try:
        parse_overlay_rows(text)
    except ValueError as err:
        raise argparse.ArgumentTypeError(str(err)) from None
    return text


def factory_spec(text: str) -> str:
    """Type: a processor factory named MODULE:FUNCTION (imported when the command runs)."""
    module, _, name = text.partition(":")
    if not (module and name):
        raise argparse.ArgumentTypeError(
            f"expected MODULE:FUNCTION, e.g. mypkg.vision:make_processor; got {text!r}"
        )
    return text


class _Renamed(argparse.Action):
    """A flag that was renamed: using it is a usage error naming the new flag."""

    def __init__(self, option_strings: list[str], dest: str, new: str = "", **kw: object) -> None:
        super().__init__(option_strings, dest, nargs="?", help=argparse.SUPPRESS)
        self.new = new

    def __call__(
        self,
        parser: argparse.ArgumentParser,
        namespace: argparse.Namespace,
        values: object,
        option_string: str | None = None,
    ) -> None:
        parser.error(f"{option_string} was renamed {self.new}: pass {self.new} {values or 'NAME'}")


def add_water(p: argparse.ArgumentParser, what: str = "water condition") -> None:
    """`--water NAME` (the water a scene is rendered in), and the old `--condition` refused.

    A mission condition (`sim trial`, `demo`, `control`) keeps `--condition`: one name, one
    meaning.
    """
    p.add_argument("--water", default="clear", choices=WATERS, metavar="NAME",
                   help=f"{what}: {WATER_NAMES}")  # fmt: skip
    p.add_argument("--condition", action=_Renamed, new="--water", dest="_renamed_condition")
