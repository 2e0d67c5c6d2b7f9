"""One voice in the command line, checked over the whole argparse tree.

Every option has a help text, and every option with a value shows its default in one form,
"(default: X)" (`cli.main.DefaultsFormatter`); metavars name what is given (no units such as
M or PX); a --condition/--conditions flag lists the names it takes.
"""

from __future__ import annotations

import argparse
import re

import pytest

from pipevision.cli import args as types
from pipevision.cli.main import DefaultsFormatter, build_parser, parsers
from pipevision.mission.conditions import MISSION_CONDITIONS
from pipevision.sim.render.water import WATERS

UNITS = {"M", "MM", "CM", "PX", "S", "MS", "NS", "DEG", "RAD", "HZ"}


def _options() -> list[tuple[str, argparse.Action]]:
    return [
        (p.prog, a)
        for p in parsers(build_parser())
        for a in p._actions
        # a renamed flag is hidden (SUPPRESS): it only says its new name
        if a.option_strings
        and not isinstance(a, argparse._HelpAction)
        and a.help != argparse.SUPPRESS
    ]


OPTIONS = _options()
IDS = [f"{prog} {max(a.option_strings, key=len)}" for prog, a in OPTIONS]


def _shown_help(prog: str, action: argparse.Action) -> str:
    text = DefaultsFormatter(prog)._get_help_string(action) or ""
    return text % {**vars(action), "prog": prog}


def test_the_tree_is_walked():
    progs = {prog for prog, _ in OPTIONS}
    assert {"pipevision detect", "pipevision sim trial", "pipevision calibrate stereo"} <= progs
    assert len(OPTIONS) > 120


@pytest.mark.parametrize(("prog", "action"), OPTIONS, ids=IDS)
def test_every_option_has_help_and_shows_its_default(prog, action):
    assert action.help and action.help.strip(), "no help text"
    shown = _shown_help(prog, action)
    d = action.default
    if d is not None and d is not argparse.SUPPRESS and not isinstance(d, bool):
        assert "default" in shown, shown
        if "default:" in shown and "%(default)" not in (action.help or ""):
            assert shown.endswith(f"(default: {d})"), shown


@pytest.mark.parametrize(("prog", "action"), OPTIONS, ids=IDS)
def test_metavars_name_what_is_given(prog, action):
    mv = action.metavar
    if mv is None or isinstance(mv, tuple):
        return
    assert mv not in UNITS, f"{mv}: a unit, not a name (put the unit in the help)"
    assert re.fullmatch(r"[A-Z][A-Z0-9_]*|[A-Za-z0-9_.:/,]+", mv), mv


def test_the_cli_knows_the_registries_names():
    assert types.MISSION_CONDITIONS == tuple(MISSION_CONDITIONS)
    assert types.WATERS == tuple(WATERS)


def test_condition_flags_list_their_names():
    """--water is the water a scene is rendered in, --condition(s) the mission's: one meaning."""
    seen = set()
    for prog, action in OPTIONS:
        flag = max(action.option_strings, key=len)
        if flag not in ("--condition", "--conditions", "--water"):
            continue
        seen.add(flag)
        names = WATERS if flag == "--water" else MISSION_CONDITIONS
        text = _shown_help(prog, action) + " ".join(action.choices or ())
        missing = [n for n in names if n not in text]
        assert not missing, f"{prog} {flag} does not name {missing}"
    assert seen == {"--condition", "--conditions", "--water"}


def test_a_renamed_flag_names_its_new_name(capsys):
    from pipevision.cli import main

    assert main(["render", "--condition", "night", "--out", "x"]) == 2
    assert "--condition was renamed --water: pass --water night" in capsys.readouterr().err


def test_every_help_page_renders():
    for p in parsers(build_parser()):
        assert p.format_help().startswith("usage: ")


def test_the_parser_is_built_without_numpy():
    """`pipevision --help` stays quick: building the parser imports no numpy (nor anything big)."""
    import subprocess
    import sys

    code = (
        "import sys; from pipevision.cli.main import build_parser as b; b(); "
        "print(sorted(sys.modules))"
    )
    mods = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    loaded = set(eval(mods.stdout))  # noqa: S307 (our own printed list)
    assert not loaded & {"numpy", "scipy", "cv2", "numba", "open3d", "rerun", "pinocchio", "zmq"}
