"""The `pipevision` command line: one module per command group, each a thin layer.

A module declares its arguments (`add`), checks them with the types of `cli.args`, calls one
library function and prints its result. `main` applies the error policy (docs/reliability.md).
"""

from __future__ import annotations

from pipevision.cli.main import build_parser, main

__all__ = ["build_parser", "main"]
