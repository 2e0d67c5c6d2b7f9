"""The `pipevision` command: the parser of every subcommand, and the error policy.

Every failure a user can cause reaches `main` as a `PipevisionError` and leaves as one line,
`pipevision CMD: error: MESSAGE`, with the error's exit code (docs/reliability.md); anything
else is a bug and says so in one line (exit 70). `--debug`, anywhere on the line, prints the
traceback as well.
"""

from __future__ import annotations

import argparse
import errno
import functools
import sys
import traceback
import warnings
from collections.abc import Sequence
from typing import Any

from pipevision.cli import (
    bags,
    calibrate,
    config,
    control,
    demo,
    detect,
    render,
    sim,
    stream,
    tune,
    view,
)
from pipevision.cli.hints import unrecognized_hint
from pipevision.cli.vectors import attach_vector_values
from pipevision.errors import (
    EXIT_INTERNAL,
    EXIT_INTERRUPTED,
    EXIT_IO,
    EXIT_USAGE,
    PipevisionError,
)

COMMANDS = (render, detect, demo, sim, control, calibrate, bags, stream, view, config, tune)


class DefaultsFormatter(argparse.HelpFormatter):
    """Every option's help shows its default in one form, "(default: X)", unless it says it."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        text = action.help or ""
        d = action.default
        shown = "default" in text or d is None or d is argparse.SUPPRESS or isinstance(d, bool)
        if shown or not action.option_strings:
            return text
        return f"{text} (default: %(default)s)"


def parsers(parser: argparse.ArgumentParser) -> list[argparse.ArgumentParser]:
    """`parser` and every subcommand's parser below it, depth first."""
    out = [parser]
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub in dict.fromkeys(action.choices.values()):  # aliases once
                out += parsers(sub)
    return out


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the `pipevision` command, with every subcommand."""
    parser = argparse.ArgumentParser(
        prog="pipevision",
        description="Stereo vision and task-priority control for underwater pipe grasping.",
        epilog="exit codes: 0 ok, 1 the job failed, 2 usage or configuration, 3 unusable input, "
        "4 output or endpoint, 70 internal error (see docs/reliability.md)",
    )
    parser.add_argument(
        "--debug", action="store_true", help="show the traceback of an error (any position)"
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for module in COMMANDS:
        module.add(sub)
    for p in parsers(parser):
        p.formatter_class = DefaultsFormatter
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the `pipevision` command; returns the process exit code."""
    argv = list(sys.argv[1:] if argv is None else argv)
    cut = argv.index("--") if "--" in argv else len(argv)
    debug = "--debug" in argv[:cut]
    argv = [a for i, a in enumerate(argv) if not (a == "--debug" and i < cut)]
    parser = build_parser()
    try:
        args, extras = parser.parse_known_args(attach_vector_values(argv))
        if extras:
            owner = getattr(args, "parser", parser)
            hint = unrecognized_hint(argv, extras)
            owner.error(
                f"unrecognized arguments: {' '.join(extras)}" + (f"; {hint}" if hint else "")
            )
    except SystemExit as exit_:  # argparse: --help (0) or a usage error (2, message printed)
        return exit_.code if isinstance(exit_.code, int) else EXIT_USAGE
    if not hasattr(args, "run"):
        parser.print_help()
        return EXIT_USAGE
    prog = args.parser.prog
    show = warnings.showwarning
    if not debug:  # a warning in one line, not Python's file:line and source line
        warnings.showwarning = functools.partial(_warning_line, prog)
    swallowed: list[BaseException] = []  # a Ctrl-C that C code, calling Python back, caught
    hook, sys.unraisablehook = sys.unraisablehook, functools.partial(_unraisable, swallowed)
    try:
        return int(args.run(args))
    except PipevisionError as err:
        return _fail(prog, str(err), err.exit_code, debug)
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except OSError as err:  # an I/O failure the library did not wrap: name the file
        where = f"{err.filename}: " if err.filename else ""
        if not err.filename and err.errno in (errno.ENOSPC, errno.EPIPE, errno.EIO):
            where = "cannot write to standard output: "  # (the library names its files)
        return _fail(prog, f"{where}{err.strerror or err}", EXIT_IO, debug)
    except Warning as err:  # python -W error / PYTHONWARNINGS=error made a warning an error
        return _fail(prog, f"{err} (a warning, made an error by -W / PYTHONWARNINGS)",
                     EXIT_USAGE, debug)  # fmt: skip
    except Exception as err:
        if swallowed or _from_interrupt(err):  # numba compiling: llvmlite's callback caught
            if debug:  # the Ctrl-C, numba then failed with "no compiled object yet"; or a
                # Ctrl-C as a compiled kernel returned (SystemError: "returned a result with an
                # exception set"): the user's interrupt, not a bug
                traceback.print_exc()
            print(f"{prog}: interrupted", file=sys.stderr)
            return EXIT_INTERRUPTED
        text = f"internal error ({type(err).__name__}: {err}); this is a bug"
        if not debug:
            text += ": rerun with --debug to see the traceback, and report it"
        return _fail(prog, text, EXIT_INTERNAL, debug)
    finally:
        sys.unraisablehook, warnings.showwarning = hook, show


def _from_interrupt(err: BaseException) -> bool:
    """Whether a KeyboardInterrupt is in the exception's chain (its causes and contexts)."""
    seen: set[int] = set()
    e: BaseException | None = err
    while e is not None and id(e) not in seen:
        if isinstance(e, KeyboardInterrupt):
            return True
        seen.add(id(e))
        e = e.__cause__ or e.__context__
    return False


def _unraisable(swallowed: list[BaseException], info: Any) -> None:
    """sys.unraisablehook: a Ctrl-C that C code caught (numba compiling) is kept, not printed.

    If the C code's caller then fails, the command ends as interrupted, not as a bug; if it
    goes on, the user is told to press Ctrl-C again. Anything else goes to Python's own hook.
    """
    if isinstance(info.exc_value, KeyboardInterrupt):
        swallowed.append(info.exc_value)
        note = "pipevision: Ctrl-C came while numba compiled; if the command goes on, press again"
        print(note, file=sys.stderr)
    else:
        sys.__unraisablehook__(info)


def _fail(prog: str, message: str, code: int, debug: bool) -> int:
    if debug:
        traceback.print_exc()
    print(f"{prog}: error: {message}", file=sys.stderr)
    return code


def _warning_line(prog: str, message: Warning | str, category: type[Warning], *_: object,
                  **__: object) -> None:  # fmt: skip
    """`warnings.showwarning` of the command: "pipevision detect: warning: ..." on stderr."""
    kind = "" if category is UserWarning else f" ({category.__name__})"
    print(f"{prog}: warning{kind}: {message}", file=sys.stderr)
