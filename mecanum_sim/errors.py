"""The one project error: every bad input a user can give raises a subclass of it."""

from __future__ import annotations


class MecanumSimError(ValueError):
    """Base class of every error mecanum-sim raises for bad input (a ``ValueError``); says what is wrong and valid."""


class ModelError(MecanumSimError):
    """A model file is missing or malformed, or a model variant does not exist."""


class PathError(MecanumSimError):
    """A reference path (name, callable or CSV file) is invalid."""


class ConfigError(MecanumSimError):
    """An option (env keyword, CLI flag, controller parameter) has an invalid value."""


class RecordingError(MecanumSimError):
    """A recording cannot be written (folder missing or unwritable, bad suffix, or the write failed)."""
