"""Errors raised by the gesture package.

    GestureError (Exception)
    ├── SourceError          a camera, video, image or recording cannot be opened or read
    ├── LandmarkError        landmarks are malformed (NaN, wrong shape, wrong CSV columns)
    ├── ModelError           the classifier's weights or metadata are missing or incompatible
    └── ConfigError          a command-mapping / recognizer configuration is invalid

`gcs_plugin.errors.DronePaintError` is registered as their common base.
"""

from __future__ import annotations


class GestureError(Exception):
    """Base of all gesture-package errors."""


class SourceError(GestureError):
    """A frame source (camera, video, image, recording) cannot be opened or read."""


class LandmarkError(GestureError, ValueError):
    """Hand landmarks are malformed: NaN/inf, wrong shape, missing CSV columns."""


class ModelError(GestureError):
    """The gesture model file or its metadata is missing or does not match the code."""


class ConfigError(GestureError, ValueError):
    """A recognizer or command-mapping configuration is invalid."""
