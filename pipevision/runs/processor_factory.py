"""The processor a run applies to each frame: the pipeline's, or one a user names.

`--processor MODULE:FUNCTION` names a factory: a module-level function of the calibration
folder that returns a `Processor` (`pipevision.vision.processor`). Its signature is checked when
it is named, its result when it is built, each with a clear UsageError.
"""

from __future__ import annotations

import dataclasses
import functools
import inspect
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

from pipevision.errors import PipevisionError, UsageError
from pipevision.vision.processor import Processor

if TYPE_CHECKING:
    from pipevision.vision.pipeline import PipelineConfig

ProcessorFactory = Callable[[Path], Processor]  # calibration folder -> processor


def pipeline_processor(
    calib_dir: Path, tracking: bool = True, config: PipelineConfig | None = None
) -> Processor:
    """The pipeline's processor for a calibration folder, tracking the end pose over frames.

    `config` (default `PipelineConfig()`) is the pipeline's settings (`--config FILE.yaml`);
    it runs with `track_pose=True` and the edge lines tracked between frames
    (`pipevision.vision.line_tracking`, whatever `line_tracking.enabled` the config says) unless
    `tracking` is False (`--no-tracking`): full detection on every frame.
    Its `cfg` goes into the manifest (a factory of one's own sets its own, or None), so that
    resuming with other settings is refused.
    """
    from pipevision.vision.pipeline import Pipeline, PipelineConfig

    base = PipelineConfig() if config is None else config
    tracking_cfg = dataclasses.replace(base.line_tracking, enabled=tracking)
    config = dataclasses.replace(base, track_pose=True, line_tracking=tracking_cfg)
    return Pipeline.from_calib(calib_dir, config)


def load_factory(
    spec: str | None, tracking: bool = True, config: PipelineConfig | None = None
) -> ProcessorFactory:
    """The processor factory named by "module:function" (None: `pipeline_processor`).

    The function takes the calibration folder and returns a `Processor` (checked by
    `build_processor`); a module-level function can be sent to worker processes. `tracking` and
    `config` go to `pipeline_processor` (the `--no-tracking` and `--config` flags of process-bag
    and stream); a factory of one's own takes neither.
    """
    if spec is None:
        if tracking and config is None:
            return pipeline_processor
        return functools.partial(pipeline_processor, tracking=tracking, config=config)
    if not tracking or config is not None:
        raise UsageError(
            f"--processor {spec!r} builds its own processor: --no-tracking and --config are "
            "for the pipeline's (leave them out, or set them in your factory)"
        )
    module, _, name = spec.partition(":")
    if not module or not name:
        raise PipevisionError(f"--processor {spec!r}: expected MODULE:FUNCTION")
    import importlib

    try:
        factory = getattr(importlib.import_module(module), name)
    except (ImportError, AttributeError) as err:
        raise PipevisionError(f"--processor {spec!r}: cannot import it ({err})") from err
    check_factory_signature(spec, factory)
    return factory


def check_factory_signature(spec: str, factory: object) -> None:
    """UsageError unless `factory` can be called with one argument, the calibration folder."""
    expected = "expected a function factory(calib_dir) -> Processor"
    if not callable(factory):
        raise UsageError(
            f"--processor {spec!r} is a {type(factory).__name__}, not a function; {expected}"
        )
    try:
        signature = inspect.signature(factory)
    except (TypeError, ValueError):  # a builtin without a signature: its call will tell
        return
    try:
        signature.bind(Path("calib"))
    except TypeError as err:
        raise UsageError(
            f"--processor {spec!r} takes ({', '.join(signature.parameters)}), so it cannot be "
            "called with the "
            f"calibration folder ({err}); {expected}"
        ) from None


def build_processor(factory: ProcessorFactory, calib: Path) -> Processor:
    """The factory's processor for `calib`; UsageError when it is no `Processor`."""
    process = factory(calib)
    if not isinstance(process, Processor):
        raise UsageError(
            f"the processor factory {factory_name(factory)} returned a "
            f"{type(process).__name__}; expected a "
            "Processor: an object with process(frame) -> Detection and a cfg attribute "
            "(pipevision.vision.processor)"
        )
    return process


def factory_name(factory: Callable[..., object]) -> str:
    """The "module:function" of a factory; a `functools.partial` is named by its function."""
    while isinstance(factory, functools.partial):
        factory = factory.func
    # reflection over a callable: a class or a callable object may lack __qualname__
    return f"{getattr(factory, '__module__', '?')}:{getattr(factory, '__qualname__', factory)}"
