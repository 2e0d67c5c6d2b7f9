"""`pipevision config`: the pipeline's settings file; `--config FILE.yaml` for the commands.

A settings file holds any `PipelineConfig` field (`pipevision config --defaults` prints them
all with their comments); the flags that name a setting (`--radius`, `--length`) override the
file's value only when they are given.
"""

from __future__ import annotations

import argparse
import dataclasses
from typing import TYPE_CHECKING

from pipevision.errors import UsageError

if TYPE_CHECKING:
    from pipevision.vision.pipeline import PipelineConfig


def add(sub: argparse._SubParsersAction) -> None:
    """Declare `config`."""
    p = sub.add_parser("config", help="print the pipeline settings file (--defaults)")
    p.add_argument("--defaults", action="store_true", help="print every setting's default (YAML)")
    p.add_argument("--check", metavar="FILE.yaml", help="load a settings file and report errors")
    p.set_defaults(run=run, parser=p)


def run(args: argparse.Namespace) -> int:
    """Print the default settings file, or check one."""
    from pipevision.vision.config_file import dump_pipeline_config, load_pipeline_config

    if args.check and args.defaults:
        raise UsageError("give one of --defaults (print every setting) and --check FILE.yaml")
    if args.check:
        load_pipeline_config(args.check)
        print(f"{args.check}: ok")
        return 0
    if not args.defaults:
        raise UsageError("say what to do: --defaults (print every setting) or --check FILE.yaml")
    print(dump_pipeline_config(), end="")
    return 0


def add_config(p: argparse.ArgumentParser) -> None:
    """The `--config FILE.yaml` option of the commands that run the pipeline."""
    p.add_argument(
        "--config",
        metavar="FILE.yaml",
        help="pipeline settings (any PipelineConfig field; `pipevision config --defaults`)",
    )


def pipeline_config(args: argparse.Namespace) -> PipelineConfig:
    """The settings of `--config` (or the defaults), with `--radius`/`--length` when given."""
    from pipevision.vision.config_file import load_pipeline_config
    from pipevision.vision.pipeline import PipelineConfig

    cfg = load_pipeline_config(args.config) if args.config else PipelineConfig()
    if getattr(args, "radius", None) is not None:
        cfg = dataclasses.replace(cfg, radius_m=args.radius)
    if getattr(args, "length", None) is not None:
        cfg = dataclasses.replace(cfg, frames=dataclasses.replace(cfg.frames, length_m=args.length))
    return cfg
