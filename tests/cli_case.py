"""One wrong input of the table behind docs/reliability.md (`cli_cases`)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Case:
    """One command line, the exit code it must give and words its error line must hold."""

    what: str  # the mistake, in a few words (the doc table's first column)
    argv: str  # the command line after `pipevision`, with {pair} {file} {tmp} placeholders
    code: int  # expected exit code
    words: tuple[str, ...] = ()  # words the error line (or, for code 0, stdout) must hold
    stdout: tuple[str, ...] = ()  # words stdout must hold (a result kept despite an error)
    # "ipc_busy": another publisher holds {tmp}/busy.ipc; "no_display": DISPLAY etc. unset
    setup: str | None = None
    render: bool = False  # needs a rendered pair (a pipe in view); the others take blank images
