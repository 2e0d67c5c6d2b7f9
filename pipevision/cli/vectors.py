"""Vector-valued options of the `pipevision` command (`--gravity`, `--joints`).

They are declared with `add_vector` so that negative numbers work as written
(`--gravity -0.03,0.6,0.8`): `attach_vector_values` rewrites such a pair of arguments to
`--gravity=-0.03,0.6,0.8` before argparse sees them (argparse would read the value as an
unknown option).
"""

from __future__ import annotations

import argparse
import re
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import numpy as np

VECTOR_OPTIONS: set[str] = set()  # option strings declared with `add_vector`
_NUMBERS = re.compile(r"^\s*-?(\d|\.\d)[\d.eE+-]*(\s*,\s*-?[\d.eE+-]*(\d|nan|inf))*\s*$")


def attach_vector_values(argv: Sequence[str]) -> list[str]:
    """`--gravity -0.03,0.6,0.8` -> `--gravity=-0.03,0.6,0.8` for every vector option."""
    out: list[str] = []
    i = 0
    while i < len(argv):
        arg = argv[i]
        nxt = argv[i + 1] if i + 1 < len(argv) else None
        if (
            arg in VECTOR_OPTIONS
            and nxt is not None
            and nxt.startswith("-")
            and _NUMBERS.match(nxt)
        ):
            out.append(f"{arg}={nxt}")
            i += 2
            continue
        out.append(arg)
        i += 1
    return out


def vector(
    n: int, nonzero: bool = False, max_abs: float | None = None, unit: str = ""
) -> Callable[[str], np.ndarray]:
    """Type: `n` comma-separated finite numbers.

    With `nonzero` they are a direction: not all zero, and scaled to a largest component of 1
    where their norm would overflow (1e308,1e308,0). With `max_abs` each is at most that in
    size, `unit` named in the refusal.
    """

    def parse(text: str) -> np.ndarray:
        import numpy as np  # here, not at the top: `pipevision --help` needs no numpy

        try:
            v = np.array([float(x) for x in text.replace(" ", "").split(",")])
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"expected {n} comma-separated numbers such as {_example(n)}, got {text!r}"
            ) from None
        if v.shape != (n,) or not np.all(np.isfinite(v)):
            raise argparse.ArgumentTypeError(
                f"expected {n} comma-separated finite numbers such as {_example(n)}, got {text!r}"
            )
        if nonzero and not np.any(v != 0):
            raise argparse.ArgumentTypeError(
                f"got the zero vector {text!r}; a direction needs a non-zero vector, "
                "e.g. 0,1,0 (gravity along the camera's y, image down)"
            )
        if max_abs is not None and np.max(np.abs(v)) > max_abs:
            raise argparse.ArgumentTypeError(
                f"{text!r} has a value beyond {max_abs:.4g}: are these {unit}?"
            )
        if nonzero and np.max(np.abs(v)) > 1e150:  # its norm would overflow: the direction
            v = v / np.max(np.abs(v))
        return v

    return parse


def _example(n: int) -> str:
    return "-0.03,0.6,0.8" if n == 3 else ",".join(["0"] * n)


def add_vector(
    p: argparse.ArgumentParser,
    flag: str,
    n: int,
    help: str,
    nonzero: bool = False,
    max_abs: float | None = None,
    unit: str = "",
) -> None:
    """Declare a vector-valued option whose value may start with a minus sign."""
    VECTOR_OPTIONS.add(flag)
    metavar = "GX,GY,GZ" if n == 3 else ",".join(f"Q{i + 1}" for i in range(n))
    p.add_argument(flag, type=vector(n, nonzero, max_abs, unit), metavar=metavar, help=help)
