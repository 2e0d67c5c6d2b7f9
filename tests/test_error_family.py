"""Every error a user can cause is a PipevisionError: no bare builtin exception is raised.

The walk reads each module's `raise` statements (ast) and fails on a builtin exception class
(ValueError, TypeError, RuntimeError, ...) unless the allowlist below names it with the reason.
"""

from __future__ import annotations

import ast
import builtins
from pathlib import Path

import numpy as np
import pytest

from pipevision.errors import (
    ArgumentError,
    DegenerateGeometry,
    PipevisionError,
    TransformError,
)
from pipevision.io.bags.stamps import StampMatcher
from pipevision.transforms import check_T, frame_from_axis_and_gravity

PACKAGE = Path(__file__).resolve().parents[1] / "pipevision"

#: (module path under pipevision/, enclosing function, exception): raises that stay builtin.
ALLOWED = {
    # a module's __getattr__ must raise AttributeError (the lazy public names, PEP 562)
    ("__init__.py", "__getattr__", "AttributeError"),
    ("calibration/__init__.py", "__getattr__", "AttributeError"),
    # len() of an endless source: Python's protocol for "no length" is TypeError
    ("sim/render/render_source.py", "__len__", "TypeError"),
    # the abstract methods of the line filters' base class
    ("vision/edges/line_filters.py", "_correct", "NotImplementedError"),
    ("vision/edges/line_filters.py", "_predict", "NotImplementedError"),
    ("vision/edges/line_filters.py", "_start", "NotImplementedError"),
    ("vision/edges/line_filters.py", "_state_rates", "NotImplementedError"),
    # json.dumps' `default` hook: TypeError is its protocol for "cannot encode" (json_line
    # catches it and takes the plain_json path)
    ("io/results.py", "_as_json", "TypeError"),
    # caught on the next line up (decode_image), which raises BagFormatError with the topic
    ("io/bags/reader.py", "_unpadded", "ValueError"),
    # internal invariant: the band search is only given the frame its own box made
    ("vision/edges/band_search.py", "search_bands", "ValueError"),
}


def _builtin_raises() -> set[tuple[str, str, str]]:
    """(module, enclosing function, exception name) of every `raise Builtin(...)`."""
    found = set()
    for path in sorted(PACKAGE.rglob("*.py")):
        tree = ast.parse(path.read_text(), str(path))
        stack: list[tuple[ast.AST, str]] = [(tree, "<module>")]
        while stack:
            node, func = stack.pop()
            for child in ast.iter_child_nodes(node):
                name = func
                if isinstance(child, ast.FunctionDef | ast.AsyncFunctionDef):
                    name = child.name
                if isinstance(child, ast.Raise) and child.exc is not None:
                    exc = child.exc.func if isinstance(child.exc, ast.Call) else child.exc
                    cls = getattr(builtins, exc.id, None) if isinstance(exc, ast.Name) else None
                    if isinstance(cls, type) and issubclass(cls, BaseException):
                        found.add((path.relative_to(PACKAGE).as_posix(), name, exc.id))
                stack.append((child, name))
    return found


def test_no_bare_builtin_exception_outside_the_allowlist():
    found = _builtin_raises()
    unexpected = sorted(found - ALLOWED)
    assert not unexpected, (
        f"raise a pipevision.errors class (ArgumentError is also a ValueError), or add the "
        f"raise to ALLOWED with the reason: {unexpected}"
    )
    stale = sorted(ALLOWED - found)
    assert not stale, f"ALLOWED names raises that are gone: {stale}"


@pytest.mark.parametrize(
    ("T", "match"),
    [
        (np.eye(3), r"T_a_b must be a \(4, 4\) transform, got shape \(3, 3\)"),
        (np.diag([1.0, 1.0, -1.0, 1.0]), "rotation part is not orthonormal"),
        (np.vstack([np.eye(4)[:3], [0.0, 0.0, 1.0, 1.0]]), "last row must be"),
    ],
)
def test_check_T_raises_a_transform_error_that_is_still_a_value_error(T, match):
    with pytest.raises(TransformError, match=match) as info:
        check_T(T, "T_a_b")
    assert isinstance(info.value, PipevisionError) and isinstance(info.value, ValueError)
    assert info.value.exit_code == 3


def test_stamp_matcher_refuses_a_negative_tolerance_as_an_argument_error():
    with pytest.raises(ArgumentError, match="tolerance_ns must be >= 0, got -1"):
        StampMatcher(-1)
    with pytest.raises(ValueError):  # callers that caught ValueError still do
        StampMatcher(-1)


def test_degenerate_geometry_is_in_the_family():
    with pytest.raises(DegenerateGeometry, match="gravity is parallel to the axis"):
        frame_from_axis_and_gravity([0.0, 0.0, 1.0], [0.0, 0.0, 9.81])
