"""The exceptions pipevision raises: one base class, a few named for what went wrong.

Each class carries the exit code the command line turns it into (docs/reliability.md):
2 a command-line or configuration value is wrong, 3 an input file or stream is unusable,
4 an output cannot be written or an endpoint cannot be bound. A command whose job ran but
failed (a trial that did not grasp, a bag not read to its end) exits 1; a bug exits 70.
"""

from __future__ import annotations

import math

EXIT_OK = 0
EXIT_FAILED_RUN = 1  # the command ran, its job did not succeed
EXIT_USAGE = 2  # a wrong flag value or configuration (argparse uses 2 as well)
EXIT_INPUT = 3  # an input file, bag, image or calibration is unusable
EXIT_IO = 4  # an output cannot be written, an endpoint cannot be bound
EXIT_INTERNAL = 70  # an unexpected error: a bug (`--debug` shows the traceback)
EXIT_INTERRUPTED = 130


class PipevisionError(Exception):
    """Base class of every error pipevision raises on bad input or set-up."""

    exit_code: int = EXIT_INPUT


class UsageError(PipevisionError):
    """A command-line value is wrong: out of range, not finite, the wrong shape."""

    exit_code = EXIT_USAGE


class ArgumentError(PipevisionError, ValueError):
    """A function's argument is outside its domain: the wrong shape, out of range, unknown.

    Also a ValueError (what these raised before), so `except ValueError` still catches it.
    """

    exit_code = EXIT_USAGE


class TransformError(ArgumentError):
    """An array meant as a rigid transform T_a_b is not one: not (4, 4), not a rotation."""

    exit_code = EXIT_INPUT


class DegenerateGeometry(ArgumentError):
    """Valid inputs whose geometry has no answer: parallel lines, the camera inside the pipe."""

    exit_code = EXIT_INPUT


class ConfigError(PipevisionError):
    """A configuration value or file is invalid."""

    exit_code = EXIT_USAGE


class CalibrationError(PipevisionError):
    """A calibration file or data set is missing, malformed or inconsistent."""


class ImplausibleCalibration(CalibrationError):
    """A calibration converged on a result no real rig gives.

    A 280 m baseline, a hand-eye error of kilometres: nothing is written unless the user
    insists (--accept-implausible).
    """

    exit_code = EXIT_FAILED_RUN


class ModelError(PipevisionError):
    """A robot model (URDF) cannot be loaded or lacks a needed link or joint."""


class ImageError(PipevisionError):
    """An image cannot be read or does not match the calibration."""


class BagFormatError(PipevisionError):
    """A bag cannot be read, lacks the needed topics or holds an unknown encoding."""


class ProvenanceError(PipevisionError):
    """An output folder holds results made with other inputs, calibration or settings."""

    exit_code = EXIT_USAGE


class OutputError(PipevisionError):
    """An output path cannot be written, or an endpoint or port cannot be bound."""

    exit_code = EXIT_IO


def check_positive(name: str, value: float, hint: str = "") -> None:
    """ConfigError unless `value` is a finite number > 0; `name` says whose value it is."""
    if not _number(name, value, hint) > 0:
        raise ConfigError(f"{name} must be a finite number > 0, got {value!r}{hint}")


def check_non_negative(name: str, value: float, hint: str = "") -> None:
    """ConfigError unless `value` is a finite number >= 0 (0: a setting turned off)."""
    if not _number(name, value, hint) >= 0:
        raise ConfigError(f"{name} must be a finite number >= 0, got {value!r}{hint}")


def _number(name: str, value: float, hint: str) -> float:
    """`value` as a float, NaN when it is no finite number; ConfigError for a text or a bool."""
    if isinstance(value, (str, bytes, bool)):  # float("0.05") works, and fails deep inside later
        raise ConfigError(
            f"{name} must be a number, got the {type(value).__name__} {value!r}{hint}"
        )
    try:
        x = float(value)
    except (TypeError, ValueError):
        return math.nan
    return x if math.isfinite(x) else math.nan


def check_count(name: str, value: int) -> None:
    """ConfigError unless `value` is a whole number >= 0 (not a bool, not a float)."""
    if isinstance(value, bool) or not isinstance(value, int) or value < 0:
        raise ConfigError(f"{name} must be a whole number >= 0, got {value!r}")
