"""Argument types of the command line (pipevision/cli/args.py), property-based where it helps."""

from __future__ import annotations

import argparse

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from pipevision.cli import args as types
from pipevision.cli import build_parser
from pipevision.cli.hints import unrecognized_hint
from pipevision.cli.vectors import attach_vector_values, vector

finite = st.floats(-1e6, 1e6, allow_nan=False, allow_infinity=False)


def _parse_detect(*extra: str) -> argparse.Namespace:
    argv = ["detect", "--calib", "c", "l.png", "r.png", *extra]
    return build_parser().parse_args(attach_vector_values(argv))


@given(st.lists(finite, min_size=3, max_size=3).filter(lambda v: np.linalg.norm(v) > 1e-9))
def test_gravity_with_any_signs_parses_in_the_space_and_equals_forms(v):
    text = ",".join(repr(x) for x in v)
    spaced = _parse_detect("--gravity", text).gravity
    joined = _parse_detect(f"--gravity={text}").gravity
    assert np.array_equal(spaced, np.array(v)) and np.array_equal(joined, spaced)


@given(st.lists(st.floats(-6.28, 6.28), min_size=7, max_size=7))
def test_joints_with_negative_angles_parse(q):
    text = ",".join(repr(x) for x in q)
    assert np.array_equal(_parse_detect("--joints", text).joints, np.array(q))


@given(st.text(max_size=30))
def test_a_vector_type_returns_a_finite_vector_or_refuses(text):
    try:
        v = vector(3, nonzero=True)(text)
    except argparse.ArgumentTypeError as err:
        assert "expected" in str(err) or "zero vector" in str(err)
    else:
        assert v.shape == (3,) and np.all(np.isfinite(v)) and np.linalg.norm(v) > 0


@given(st.text(max_size=20))
def test_number_types_return_what_they_promise_or_refuse(text):
    for parse, ok in (
        (types.positive, lambda x: np.isfinite(x) and x > 0),
        (types.non_negative, lambda x: np.isfinite(x) and x >= 0),
        (types.seed, lambda x: x >= 0),
        (types.count, lambda x: x >= 1),
        (types.port, lambda x: 1 <= x <= 65535),
    ):
        try:
            x = parse(text)
        except argparse.ArgumentTypeError as err:
            assert str(err).startswith("expected")
        else:
            assert ok(x)


def test_only_vector_options_get_their_value_attached():
    argv = ["detect", "--radius", "-0.05", "--gravity", "-1,0,0", "--json", "-0.5"]
    assert attach_vector_values(argv) == [
        "detect", "--radius", "-0.05", "--gravity=-1,0,0", "--json", "-0.5"
    ]  # fmt: skip


@pytest.mark.parametrize(
    "argv, extras, expected",
    [
        (["--left", "d/left1.png", "d/left2.png", "d/left3.png", "--right", "x"],
         ["d/left2.png", "d/left3.png"], "--left 'd/left*.png'"),
        (["--images", "run/img_01.jpg", "run/img_02.jpg"], ["run/img_02.jpg"],
         "--images 'run/img_*.jpg'"),
    ],
)  # fmt: skip
def test_the_glob_hint_rebuilds_the_quoted_glob(argv, extras, expected):
    hint = unrecognized_hint(argv, extras)
    assert hint is not None and "quote the glob" in hint and expected in hint


def test_no_glob_hint_for_a_mistyped_flag():
    assert unrecognized_hint(["--colour", "red"], ["--colour", "red"]) is None
    # an unknown option with a value that has a dot is no file from a glob either
    argv = ["render", "--scale", "0.5", "--out", "pair"]
    assert unrecognized_hint(argv, ["--scale", "0.5"]) is None
    assert unrecognized_hint(["--lft", "d/left1.png"], ["--lft", "d/left1.png"]) is None


@pytest.mark.parametrize("text", ["0,45,90,0,30,0,0", "0,0,0,0,0,0,-6.3", "1e308,0,0,0,0,0,0"])
def test_joints_beyond_a_turn_are_refused_as_degrees(text, capsys):
    with pytest.raises(SystemExit):
        _parse_detect(f"--joints={text}")
    assert "radians" in capsys.readouterr().err


def test_a_huge_gravity_is_scaled_to_a_direction_and_a_sane_one_kept():
    g = _parse_detect("--gravity", "1e308,1e308,-1e308").gravity
    assert np.all(np.isfinite(g)) and np.array_equal(g, [1.0, 1.0, -1.0])
    assert np.array_equal(_parse_detect("--gravity", "0,9.81,0").gravity, [0.0, 9.81, 0.0])


def test_a_warning_is_one_line_and_one_made_an_error_is_a_usage_error(monkeypatch, capsys):
    """The command prints a warning as one line (not Python's file:line and source), and one
    that `-W error` made an exception exits 2 with its words, not as an internal error."""
    import warnings

    from pipevision.cli import config
    from pipevision.cli.main import _warning_line, main

    _warning_line("pipevision detect", UserWarning("look"), UserWarning)
    _warning_line("pipevision detect", RuntimeWarning("overflow"), RuntimeWarning)
    assert capsys.readouterr().err.splitlines() == [
        "pipevision detect: warning: look",
        "pipevision detect: warning (RuntimeWarning): overflow",
    ]

    def warn_as_error(args):
        raise UserWarning("a 16-bit image")

    monkeypatch.setattr(config, "run", warn_as_error)
    with warnings.catch_warnings():
        assert main(["config", "--defaults"]) == 2
    err = capsys.readouterr().err
    assert "a 16-bit image" in err and "PYTHONWARNINGS" in err and "internal" not in err
