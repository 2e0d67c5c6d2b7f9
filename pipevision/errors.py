"""The exceptions pipevision raises: one base class, a few named for what went wrong."""

from __future__ import annotations


class PipevisionError(Exception):
    """Base class of every error pipevision raises on bad input or set-up."""


class CalibrationError(PipevisionError):
    """A calibration file or data set is missing, malformed or inconsistent."""


class ModelError(PipevisionError):
    """A robot model (URDF) cannot be loaded or lacks a needed link or joint."""


class ImageError(PipevisionError):
    """An image cannot be read or does not match the calibration."""


class BagFormatError(PipevisionError):
    """A bag cannot be read, lacks the needed topics or holds an unknown encoding."""


class ConfigError(PipevisionError):
    """A configuration value or file is invalid."""
