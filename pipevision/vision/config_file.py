"""Pipeline settings from a YAML file: `load_pipeline_config`, `dump_pipeline_config`.

A file holds any `PipelineConfig` field, nested as the dataclasses are (the ROI band is
`detect2d.roi`, with its `hue_scale`); keys it leaves out keep their defaults:

    radius_m: 0.055
    detect2d:
      roi: {hue_scale: full, hue_min: 20.0, hue_max: 40.0}
    pose_tracker:
      max_jump_m: 0.2

An unknown key or a wrong type is a `ConfigError` naming the key path
("detect2d.roi.hue_min: expected a number, got 'abc'"). `dump_pipeline_config()` prints the
full default file, each key with its comment; loading that back gives `PipelineConfig()`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from pipevision.dataclass_yaml import config_from_dict, config_to_dict, dump_config, load_config
from pipevision.vision.pipeline_config import PipelineConfig


def load_pipeline_config(path: str | Path) -> PipelineConfig:
    """The pipeline settings of a YAML file, over `PipelineConfig()`'s defaults.

    Raises:
        ConfigError: unreadable file, invalid YAML, unknown key or wrong type (named).
    """
    return load_config(path, PipelineConfig)


def pipeline_config_from_dict(doc: dict[str, Any]) -> PipelineConfig:
    """`PipelineConfig()` with the (nested) keys of `doc` set, checked as from a file."""
    return config_from_dict(PipelineConfig, doc)


def pipeline_config_to_dict(cfg: PipelineConfig) -> dict[str, Any]:
    """Every field of `cfg` as plain values (e.g. for an output manifest in JSON)."""
    return config_to_dict(cfg)


def dump_pipeline_config(cfg: PipelineConfig | None = None) -> str:
    """The full YAML text of `cfg` (default `PipelineConfig()`), with the fields' comments."""
    return dump_config(cfg if cfg is not None else PipelineConfig())
