"""Frozen config dataclasses to and from YAML: partial files, typed checks, commented dumps.

`config_from_dict(cls, doc)` overrides the defaults of `cls` (a dataclass, nested dataclasses
included) with the keys of `doc`; every value is checked against the field's annotation
(bool, int, float, str, Literal, tuples, `X | None`, nested dataclasses, numpy arrays) and a
wrong one is a `ConfigError` naming its key path ("detect2d.roi.hue_min: expected a number,
got 'abc'"); an old key the dataclass lists in its `RENAMED_KEYS` ClassVar (old -> new)
is a `ConfigError` naming the new one ("'tracker' was renamed to 'pose_tracker'").
`dump_config(cfg)` writes every field, with the comment of its line in the dataclass source,
so that `config_from_dict(type(cfg), yaml.safe_load(dump_config(cfg)))` equals `cfg`.
"""

from __future__ import annotations

import ast
import dataclasses
import difflib
import inspect
import io
import math
import re
import textwrap
import tokenize
import types
import typing
from pathlib import Path
from typing import Any, TypeVar

import numpy as np
import yaml

from pipevision.errors import ConfigError, PipevisionError
from pipevision.user_files import read_yaml_file

T = TypeVar("T")
#: Numbers in exponent form without a dot (1e-3), which YAML 1.1 leaves as strings.
EXPONENT_NUMBER = re.compile(r"^[-+]?(\d+\.?\d*|\.\d+)[eE][-+]?\d+$")
_HINT = "; `pipevision config --defaults` prints every key with its default"


def load_config(path: str | Path, cls: type[T]) -> T:
    """The `cls` instance a YAML file describes; keys it leaves out keep their defaults.

    Raises:
        ConfigError: the file is unreadable or not YAML, or a key is unknown or of a wrong type.
    """
    p = Path(path)
    doc = read_yaml_file(p, ConfigError, "config file")
    try:
        return config_from_dict(cls, {} if doc is None else doc)
    except ConfigError as err:
        raise ConfigError(f"{p}: {err}") from err


def config_from_dict(cls: type[T], doc: Any, base: T | None = None) -> T:
    """`base` (default `cls()`) with the fields `doc` (a mapping, nested for dataclasses) sets."""
    base_obj: Any = cls() if base is None else base
    return typing.cast(T, _merge(base_obj, doc, ""))


def config_to_dict(cfg: Any) -> dict[str, Any]:
    """Every init field of a config dataclass as plain YAML/JSON values (nested dicts, lists)."""
    return {f.name: _plain(getattr(cfg, f.name)) for f in _init_fields(type(cfg))}


def dump_config(cfg: Any) -> str:
    """The full YAML text of a config dataclass, each key with its source comment."""
    out: list[str] = []
    _dump(cfg, 0, out)
    return "\n".join(out) + "\n"


def check_nested_configs(cfg: Any, name: str = "") -> None:
    """ConfigError unless every field of `cfg` annotated as a dataclass holds one (nested).

    For a config's `__post_init__`: `PipelineConfig(frames=5)` is refused where it is built,
    not deep inside the first frame processed ("'int' object has no attribute ...").
    """
    name = name or type(cfg).__name__
    hints = _hints(type(cfg))
    for f in _init_fields(type(cfg)):
        t, value = hints.get(f.name), getattr(cfg, f.name)
        if not (isinstance(t, type) and dataclasses.is_dataclass(t)):
            continue
        if not isinstance(value, t):
            raise ConfigError(
                f"{name}.{f.name} must be a {t.__name__} (e.g. {t.__name__}()), got the "
                f"{type(value).__name__} {value!r}"
            )
        check_nested_configs(value, f"{name}.{f.name}")


def _init_fields(cls: type) -> list[dataclasses.Field]:
    return [f for f in dataclasses.fields(cls) if f.init]


_HINTS: dict[type, dict[str, Any]] = {}
_COMMENTS: dict[type, tuple[dict[str, str], dict[str, tuple[str, ...]]]] = {}


def _hints(cls: type) -> dict[str, Any]:
    if cls not in _HINTS:
        _HINTS[cls] = typing.get_type_hints(cls)
    return _HINTS[cls]


def _merge(base: Any, doc: Any, path: str) -> Any:
    cls = type(base)
    if not isinstance(doc, dict):
        raise ConfigError(f"{path or 'top level'}: expected a mapping of keys, got {doc!r}{_HINT}")
    names = [f.name for f in _init_fields(cls)]
    hints = _hints(cls)
    changes: dict[str, Any] = {}
    for key, value in doc.items():
        where = f"{path}.{key}" if path else str(key)
        if key not in names:
            renamed = getattr(cls, "RENAMED_KEYS", {}).get(key)
            if renamed is not None:
                raise ConfigError(
                    f"{where}: {key!r} was renamed to {renamed!r}; rename the key in your "
                    f"settings file{_HINT}"
                )
            close = difflib.get_close_matches(str(key), names, n=1)
            maybe = f" (did you mean {close[0]!r}?)" if close else ""
            raise ConfigError(
                f"{where}: unknown key{maybe}; expected one of {', '.join(names)}{_HINT}"
            )
        t = hints[key]
        current = getattr(base, key)
        if dataclasses.is_dataclass(t) and dataclasses.is_dataclass(current):
            changes[key] = _merge(current, value, where)
        else:
            changes[key] = _convert(t, value, where)
    try:
        return dataclasses.replace(base, **changes)
    except (PipevisionError, ValueError, TypeError) as err:
        raise ConfigError(f"{path or 'top level'}: {err}") from err


def _wrong(where: str, expected: str, value: Any) -> ConfigError:
    return ConfigError(f"{where}: expected {expected}, got {value!r}{_HINT}")


def _convert(t: Any, value: Any, where: str) -> Any:
    """`value` checked against the annotation `t` and converted (lists to tuples, ...)."""
    origin = typing.get_origin(t)
    args = typing.get_args(t)
    if t is Any:
        return value
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        options = [a for a in args if a is not type(None)]
        errors = []
        for a in options:
            try:
                return _convert(a, value, where)
            except ConfigError as err:
                errors.append(err)
        if len(options) == 1 and not str(errors[0]).startswith(f"{where}: "):
            raise errors[0]  # deeper down (an item of a list): the precise message
        raise _wrong(where, " or ".join(_describe(a) for a in args), value)
    if origin is typing.Literal:
        if value in args and not isinstance(value, bool):
            return value
        raise _wrong(where, f"one of {list(args)}", value)
    if t is bool:
        if isinstance(value, bool):
            return value
        raise _wrong(where, "true or false", value)
    if t is int:
        if isinstance(value, int) and not isinstance(value, bool):
            return value
        raise _wrong(where, "an integer", value)
    if t is float:
        if isinstance(value, int | float) and not isinstance(value, bool):
            return float(value)
        if isinstance(value, str) and EXPONENT_NUMBER.match(value):
            return float(value)  # YAML 1.1 (PyYAML) reads 1e-3 as a string
        raise _wrong(where, "a number", value)
    if t is str:
        if isinstance(value, str):
            return value
        raise _wrong(where, "a string", value)
    if origin is tuple:
        return _convert_tuple(args, value, where)
    if t is np.ndarray:
        try:
            arr = np.array(value, dtype=float)
        except (TypeError, ValueError) as err:
            raise _wrong(where, "a (nested) list of numbers", value) from err
        return arr
    if dataclasses.is_dataclass(t) and isinstance(t, type):
        if value is None:
            raise _wrong(where, f"a mapping of {t.__name__} keys", value)
        return _merge(t(), value, where)
    raise ConfigError(f"{where}: fields of type {t} cannot be set from a file")


def _convert_tuple(args: tuple[Any, ...], value: Any, where: str) -> tuple[Any, ...]:
    varlen = len(args) == 2 and args[1] is Ellipsis
    what = (
        f"a list, each {_describe(args[0])}"
        if varlen
        else f"a list of {len(args)} values ({', '.join(_describe(a) for a in args)})"
    )
    if not isinstance(value, list | tuple) or (not varlen and len(value) != len(args)):
        raise _wrong(where, what, value)
    kinds = [args[0]] * len(value) if varlen else list(args)
    return tuple(
        _convert(a, v, f"{where}[{i}]") for i, (a, v) in enumerate(zip(kinds, value, strict=True))
    )


def _describe(t: Any) -> str:
    names = {bool: "true or false", int: "an integer", float: "a number", str: "a string"}
    if t in names:
        return names[t]
    if t is type(None):
        return "null"
    return str(t).replace("typing.", "")


def _plain(v: Any) -> Any:
    if dataclasses.is_dataclass(v) and not isinstance(v, type):
        return config_to_dict(v)
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, tuple | list):
        return [_plain(x) for x in v]
    if isinstance(v, np.generic):
        return v.item()
    return v


def _scalar(v: Any) -> str:
    """One value in YAML flow style (floats by repr, so they load back exactly)."""
    if isinstance(v, bool) or v is None:
        return {True: "true", False: "false", None: "null"}[v]
    if isinstance(v, float):
        if math.isnan(v):
            return ".nan"
        if math.isinf(v):
            return ".inf" if v > 0 else "-.inf"
        text = repr(v)
        if "e" in text and "." not in text:
            text = text.replace("e", ".0e")  # 1e-05 -> 1.0e-05, a float to YAML 1.1
        return text
    if isinstance(v, int):
        return str(v)
    if isinstance(v, list):
        return "[" + ", ".join(_scalar(x) for x in v) + "]"
    text = yaml.safe_dump(v, default_flow_style=True, width=10_000)
    return text.removesuffix("\n").removesuffix("\n...")


def _dump(cfg: Any, indent: int, out: list[str]) -> None:
    pad = " " * indent
    comments, above = _field_comments(type(cfg))
    for f in _init_fields(type(cfg)):
        v = getattr(cfg, f.name)
        for line in above.get(f.name, ()):
            out.append(f"{pad}# {line}")
        note = f"  # {comments[f.name]}" if f.name in comments else ""
        if dataclasses.is_dataclass(v) and not isinstance(v, type):
            out.append(f"{pad}{f.name}:{note}")
            _dump(v, indent + 2, out)
        else:
            out.append(f"{pad}{f.name}: {_scalar(_plain(v))}{note}")


def _field_comments(cls: type) -> tuple[dict[str, str], dict[str, tuple[str, ...]]]:
    """Per field: its trailing source comment, and the comment lines right above it."""
    if cls not in _COMMENTS:
        _COMMENTS[cls] = _read_comments(cls)
    return _COMMENTS[cls]


def _read_comments(cls: type) -> tuple[dict[str, str], dict[str, tuple[str, ...]]]:
    try:
        source = textwrap.dedent(inspect.getsource(cls))
        tree = ast.parse(source)
        tokens = list(tokenize.generate_tokens(io.StringIO(source).readline))
    except (OSError, TypeError, SyntaxError, tokenize.TokenError):
        return {}, {}
    trailing: dict[int, str] = {}
    alone: dict[int, str] = {}
    for tok in tokens:
        if tok.type == tokenize.COMMENT:
            text = tok.string.lstrip("#").strip()
            (alone if tok.line.strip().startswith("#") else trailing)[tok.start[0]] = text
    comments: dict[str, str] = {}
    above: dict[str, tuple[str, ...]] = {}
    body = tree.body[0].body if tree.body and isinstance(tree.body[0], ast.ClassDef) else []
    for node in body:
        if not (isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name)):
            continue
        name = node.target.id
        rows = range(node.lineno, (node.end_lineno or node.lineno) + 1)
        found = [trailing[r] for r in rows if r in trailing]
        if found:
            comments[name] = found[-1]
        block: list[str] = []
        r = node.lineno - 1
        while r in alone:
            block.insert(0, alone[r])
            r -= 1
        if block:
            above[name] = tuple(block)
    return comments, above
