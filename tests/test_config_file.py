"""Pipeline settings from YAML: full round trips, partial files, errors that name the key."""

from __future__ import annotations

import dataclasses
import types
import typing

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pipevision.dataclass_yaml import EXPONENT_NUMBER, config_from_dict, dump_config
from pipevision.errors import ConfigError
from pipevision.vision.config_file import (
    dump_pipeline_config,
    load_pipeline_config,
    pipeline_config_from_dict,
    pipeline_config_to_dict,
)
from pipevision.vision.image.roi import RoiConfig
from pipevision.vision.pipeline import PipelineConfig


def _leaves(cls: type, prefix: tuple[str, ...] = ()) -> list[tuple[tuple[str, ...], object]]:
    """(key path, annotation) of every non-dataclass field under `cls`, found independently."""
    out = []
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        t = hints[f.name]
        if dataclasses.is_dataclass(t):
            out += _leaves(t, (*prefix, f.name))
        else:
            out.append(((*prefix, f.name), t))
    return out


def _nest(path: tuple[str, ...], value: object) -> dict:
    doc: object = value
    for key in reversed(path):
        doc = {key: doc}
    assert isinstance(doc, dict)
    return doc


def _get(cfg: object, path: tuple[str, ...]) -> object:
    for key in path:
        cfg = getattr(cfg, key)
    return cfg


LEAVES = _leaves(PipelineConfig)


def test_the_default_file_loads_back_to_the_defaults_exactly(tmp_path):
    path = tmp_path / "defaults.yaml"
    path.write_text(dump_pipeline_config())
    assert load_pipeline_config(path) == PipelineConfig()
    # every field is in the file, and the dict form holds the same values
    doc = yaml.safe_load(path.read_text())
    for keys, _ in LEAVES:
        assert _get(PipelineConfig(), keys) == pytest.approx(_nest_get(doc, keys))
    assert pipeline_config_to_dict(PipelineConfig()) == doc


def _nest_get(doc: object, keys: tuple[str, ...]) -> object:
    for k in keys:
        assert isinstance(doc, dict) and k in doc, keys
        doc = doc[k]
    return tuple(doc) if isinstance(doc, list) else doc


def test_the_default_file_carries_the_field_comments():
    text = dump_pipeline_config()
    assert "radius_m: 0.05  # known pipe radius [m]" in text
    assert "hue_scale: full  # scale of hue_min / hue_max" in text
    assert "range_m: [0.5, 4.0]" in text


def test_a_changed_config_round_trips():
    cfg = pipeline_config_from_dict(
        {
            "radius_m": 0.0625,
            "track_pose": True,
            "detect2d": {"roi": {"hue_scale": "deg", "hue_min": 0.1 + 0.2, "max_blobs": 1}},
            "pose_tracker": {"range_m": [0.25, 1e300]},
            "frames": {"grasp_xyz_m": [0.1, -0.2, 1 / 3]},
        }
    )
    assert cfg.detect2d.roi.hue_min == 0.1 + 0.2 and cfg.pose_tracker.range_m == (0.25, 1e300)
    assert pipeline_config_from_dict({"radius_m": "5e-2"}).radius_m == 0.05
    assert pipeline_config_from_dict(yaml.safe_load(dump_pipeline_config(cfg))) == cfg


@pytest.mark.parametrize(
    ("old", "new", "value"),
    [
        ("track", "track_pose", "true"),
        ("tracker", "pose_tracker", "{max_jump_m: 0.2}"),
        ("tracking", "line_tracking", "{enabled: true}"),
    ],
)
def test_an_old_key_names_the_key_that_replaced_it(tmp_path, old, new, value):
    path = tmp_path / "old.yaml"
    path.write_text(f"radius_m: 0.06\n{old}: {value}\n")
    with pytest.raises(ConfigError, match=f"{old}: '{old}' was renamed to '{new}'; rename the key"):
        load_pipeline_config(path)
    # the new key takes the same value
    assert getattr(pipeline_config_from_dict(yaml.safe_load(f"{new}: {value}")), new)


def test_a_partial_file_overrides_only_its_keys(tmp_path):
    path = tmp_path / "mine.yaml"
    path.write_text("radius_m: 0.06\ndetect2d:\n  roi: {hue_min: 20, hue_max: 40}\n")
    cfg = load_pipeline_config(path)
    want = dataclasses.replace(
        PipelineConfig(),
        radius_m=0.06,
        detect2d=dataclasses.replace(
            PipelineConfig().detect2d,
            roi=dataclasses.replace(RoiConfig(), hue_min=20.0, hue_max=40.0),
        ),
    )
    assert cfg == want
    assert isinstance(cfg.detect2d.roi.hue_min, float)
    (tmp_path / "empty.yaml").write_text("")
    assert load_pipeline_config(tmp_path / "empty.yaml") == PipelineConfig()


@pytest.mark.parametrize(
    ("text", "words"),
    [
        (
            "detect2d:\n  roi:\n    hue_min: abc\n",
            "detect2d.roi.hue_min: expected a number, got 'abc'",
        ),
        (
            "detect2d:\n  roi:\n    hue_minn: 3\n",
            "detect2d.roi.hue_minn: unknown key (did you mean 'hue_min'?)",
        ),
        ("pose_tracker: {range_m: [1.0]}\n", "pose_tracker.range_m: expected a list of 2 values"),
        (
            "pose_tracker: {range_m: [1.0, x]}\n",
            "pose_tracker.range_m[1]: expected a number, got 'x'",
        ),
        ("pose_tracker: {min_hits: 2.5}\n", "pose_tracker.min_hits: expected an integer, got 2.5"),
        ("track_pose: 1\n", "track_pose: expected true or false, got 1"),
        ("radius_m: true\n", "radius_m: expected a number, got True"),
        ("pose_tracker: 3\n", "pose_tracker: expected a mapping of keys, got 3"),
        ("- 1\n- 2\n", "top level: expected a mapping of keys"),
        ("detect2d: {roi: {hue_scale: bogus}}\n", "detect2d.roi: hue_scale 'bogus' unknown"),
        ("radius_m: [0.05\n", "not valid YAML"),
    ],
)
def test_errors_name_the_file_and_the_key(tmp_path, text, words):
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError) as err:
        load_pipeline_config(path)
    assert str(path) in str(err.value)
    assert words in str(err.value)


def test_a_missing_file_is_a_config_error(tmp_path):
    with pytest.raises(ConfigError, match="config file .*nope.yaml: file not found"):
        load_pipeline_config(tmp_path / "nope.yaml")


def _wrong_values(t: object) -> st.SearchStrategy:
    """Values a field of annotation `t` must refuse."""
    # a string is no number, "1.5" neither; only 1e-3 is read as one (YAML 1.1 misses it)
    texts = st.text(max_size=5).filter(lambda s: not EXPONENT_NUMBER.match(s))
    lists = st.lists(st.integers(), min_size=0, max_size=4)
    maps = st.dictionaries(st.text(max_size=3), st.integers(), min_size=1, max_size=2)
    if t is float:
        return st.one_of(texts, st.booleans(), lists, maps)
    if t is int:
        return st.one_of(texts, st.booleans(), lists, maps, st.floats(allow_nan=False))
    if t is bool:
        return st.one_of(texts, st.integers(), st.floats(allow_nan=False), lists, maps)
    if t is str:
        return st.one_of(st.integers(), st.floats(allow_nan=False), st.booleans(), lists, maps)
    options = [a for a in typing.get_args(t) if a is not type(None)]
    if typing.get_origin(t) is types.UnionType and len(options) == 1:  # X | None: None is valid
        return _wrong_values(options[0])
    if typing.get_origin(t) is tuple:
        n = len(typing.get_args(t))
        bad_len = st.lists(st.floats(allow_nan=False), max_size=6).filter(lambda v: len(v) != n)
        bad_item = st.lists(texts, min_size=n, max_size=n)
        return st.one_of(bad_len, bad_item, texts, st.floats(allow_nan=False), maps)
    raise AssertionError(f"no wrong values for {t}")


@st.composite
def wrong_typed(draw: st.DrawFn) -> tuple[tuple[str, ...], object]:
    keys, t = draw(st.sampled_from(LEAVES))
    return keys, draw(_wrong_values(t))


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(wrong_typed())
def test_property_any_wrong_type_is_a_config_error_naming_its_key(case):
    keys, value = case
    with pytest.raises(ConfigError) as err:
        pipeline_config_from_dict(_nest(keys, value))
    assert ".".join(keys) in str(err.value)


@st.composite
def unknown_key(draw: st.DrawFn) -> tuple[tuple[str, ...], str]:
    keys, _ = draw(st.sampled_from(LEAVES))
    depth = draw(st.integers(0, len(keys) - 1))
    parent = keys[:depth]
    known = {f.name for f in dataclasses.fields(type(_get(PipelineConfig(), parent)))}
    name = draw(st.text("abcdefghijklmnopqrstuvwxyz_", min_size=1, max_size=12))
    return parent, name if name not in known else name + "_x"


@settings(max_examples=100, deadline=None)
@given(unknown_key(), st.one_of(st.integers(), st.text(max_size=3), st.none()))
def test_property_any_unknown_key_is_a_config_error_naming_its_path(case, value):
    parent, name = case
    with pytest.raises(ConfigError, match="unknown key") as err:
        pipeline_config_from_dict(_nest((*parent, name), value))
    assert ".".join((*parent, name)) + ": unknown key" in str(err.value)


@dataclasses.dataclass(frozen=True)
class _Other:
    """A config with the annotation kinds PipelineConfig does not use (yet)."""

    mode: typing.Literal["a", "b"] = "a"  # a choice
    limit: float | None = None  # optional
    sizes: tuple[int, ...] = (1, 2)  # any length
    table: np.ndarray = dataclasses.field(default_factory=lambda: np.eye(2))


def test_literals_optionals_variable_tuples_and_arrays():
    cfg = config_from_dict(_Other, {"mode": "b", "limit": 2, "sizes": [3], "table": [[1, 2]]})
    assert (cfg.mode, cfg.limit, cfg.sizes) == ("b", 2.0, (3,))
    np.testing.assert_array_equal(cfg.table, [[1.0, 2.0]])
    assert config_from_dict(_Other, {"limit": None}).limit is None
    back = config_from_dict(_Other, yaml.safe_load(dump_config(cfg)))
    assert (back.mode, back.limit, back.sizes) == ("b", 2.0, (3,))
    np.testing.assert_array_equal(back.table, cfg.table)
    assert "mode: b  # a choice" in dump_config(cfg)
    with pytest.raises(ConfigError, match=r"mode: expected one of \['a', 'b'\], got 'c'"):
        config_from_dict(_Other, {"mode": "c"})
    with pytest.raises(ConfigError, match=r"sizes\[1\]: expected an integer"):
        config_from_dict(_Other, {"sizes": [1, "x"]})
    with pytest.raises(ConfigError, match="limit: expected a number or null"):
        config_from_dict(_Other, {"limit": "x"})


def test_the_printed_defaults_load_back_to_the_default_config(tmp_path, capsys):
    from pipevision.cli import main

    assert main(["config", "--defaults"]) == 0
    path = tmp_path / "defaults.yaml"
    path.write_text(capsys.readouterr().out)
    assert load_pipeline_config(path) == PipelineConfig()


def test_detect_takes_its_settings_from_the_file_and_the_flags_override_them(tmp_path):
    import argparse

    from pipevision.cli.config import pipeline_config

    path = tmp_path / "s.yaml"
    path.write_text("radius_m: 0.07\nframes:\n  length_m: 2.5\n")
    ns = argparse.Namespace(config=str(path), radius=None, length=None)
    cfg = pipeline_config(ns)
    assert (cfg.radius_m, cfg.frames.length_m) == (0.07, 2.5)
    ns = argparse.Namespace(config=str(path), radius=0.04, length=None)
    cfg = pipeline_config(ns)
    assert (cfg.radius_m, cfg.frames.length_m) == (0.04, 2.5)


def test_process_bag_runs_with_the_settings_file_and_resumes_only_with_the_same(tmp_path, capsys):
    """--config reaches the pipeline of process-bag (recorded in the manifest); a rerun with the
    same file and --no-tracking resumes (the factory's name is stable), another file is refused."""
    import json

    from pipevision.cli import main
    from pipevision.sim.render.render_source import make_sample_bag

    bag = make_sample_bag(tmp_path / "s.bag", 2, fmt="ros1", scale=0.125, seed=3)
    settings = tmp_path / "s.yaml"
    settings.write_text("radius_m: 0.07\ndetect2d:\n  roi:\n    min_area_px: 50\n")
    out = tmp_path / "out"
    argv = ["process-bag", str(bag), "--out", str(out), "--no-progress", "--no-tracking"]
    assert main([*argv, "--config", str(settings)]) == 0
    record = json.loads((out / "manifest.json").read_text())["bags"]["s"]
    config = record["config"]["processor"]["config"]
    assert (
        record["config"]["processor"]["factory"] == "pipevision.runs.process_bag:pipeline_processor"
    )
    assert config["radius_m"] == 0.07 and config["detect2d"]["roi"]["min_area_px"] == 50
    assert config["line_tracking"]["enabled"] is False
    assert main([*argv, "--config", str(settings)]) == 0  # resumes: nothing to do
    settings.write_text("radius_m: 0.08\n")
    capsys.readouterr()
    assert main([*argv, "--config", str(settings)]) == 2
    assert "radius_m" in capsys.readouterr().err
