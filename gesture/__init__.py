"""gesture: camera frames -> hands -> gestures -> debounced operator commands (knows no drones).

Pipeline: `sources` (frames) -> `tracking` (MediaPipe -> `HandLandmarks`) -> `features` ->
`classifier` (`GestureReading`) -> `commands` (`CommandRecognizer` -> `Command`).
Training and measuring the classifier: `datasets` (the labelled CSVs), `training`,
`cross_validation` (held-out recordings and people), `label_audit` (rows whose label contradicts
their fingers), `stream_eval` (labelled rows replayed as a stream
through the recognizer); `synthetic_hands` is the demo's virtual operator.

Exports load lazily (PEP 562), as in `sim_harness`: `gcs_plugin.errors` imports
`gesture.errors`, and every `dronepaint` run would otherwise pay ~2 s for importing torch.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "CLASSES": "gesture.datasets",
    "FEATURE_VERSION": "gesture.features",
    "TRACKER_BACKENDS": "gesture.tracking",
    "CameraSource": "gesture.sources",
    "Command": "gesture.commands",
    "CommandConfig": "gesture.commands",
    "CommandRecognizer": "gesture.commands",
    "ConfigError": "gesture.errors",
    "Frame": "gesture.sources",
    "GestureClassifier": "gesture.classifier",
    "GestureError": "gesture.errors",
    "GestureReading": "gesture.classifier",
    "HandLandmarks": "gesture.hand",
    "HandTracker": "gesture.tracking",
    "ImageSource": "gesture.sources",
    "LandmarkError": "gesture.errors",
    "LandmarkSet": "gesture.datasets",
    "MediaPipeHandTracker": "gesture.tracking",
    "MediaPipeTasksHandTracker": "gesture.tracking_tasks",
    "ModelError": "gesture.errors",
    "RecordingWriter": "gesture.sources",
    "SourceError": "gesture.errors",
    "VideoSource": "gesture.sources",
    "features_from_points": "gesture.features",
    "hand_depth_m": "gesture.commands",
    "hand_features": "gesture.features",
    "open_source": "gesture.sources",
    "open_tracker": "gesture.tracking",
    "pen_px": "gesture.commands",
    "read_landmark_csv": "gesture.datasets",
    "read_recording": "gesture.sources",
    "record": "gesture.sources",
}

__all__ = sorted(_EXPORTS, key=lambda n: (0 if n.isupper() else 1 if n[0].isupper() else 2, n))


def __getattr__(name: str) -> Any:
    if name not in _EXPORTS:
        raise AttributeError(f"module 'gesture' has no attribute {name!r}")
    return getattr(importlib.import_module(_EXPORTS[name]), name)


def __dir__() -> list[str]:
    return __all__
