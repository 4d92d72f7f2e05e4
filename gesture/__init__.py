"""gesture: camera frames -> hands -> gestures -> debounced operator commands (knows no drones).

Pipeline: `sources` (frames) -> `tracking` (MediaPipe -> `HandLandmarks`) -> `features` ->
`classifier` (`GestureReading`) -> `commands` (`CommandRecognizer` -> `Command`).
Training and measuring the classifier: `datasets` (the labelled CSVs), `training`, `label_audit`
(rows whose label contradicts their fingers), `stream_eval` (labelled rows replayed as a stream
through the recognizer); `synthetic_hands` is the demo's virtual operator.
"""

from gesture.classifier import GestureClassifier, GestureReading
from gesture.commands import (
    Command,
    CommandConfig,
    CommandRecognizer,
    hand_depth_m,
    pen_px,
)
from gesture.datasets import CLASSES, LandmarkSet, read_landmark_csv
from gesture.errors import ConfigError, GestureError, LandmarkError, ModelError, SourceError
from gesture.features import FEATURE_VERSION, features_from_points, hand_features
from gesture.hand import HandLandmarks
from gesture.sources import (
    CameraSource,
    Frame,
    ImageSource,
    RecordingWriter,
    VideoSource,
    open_source,
    read_recording,
    record,
)
from gesture.tracking import HandTracker, MediaPipeHandTracker

__all__ = [
    "CLASSES",
    "FEATURE_VERSION",
    "CameraSource",
    "Command",
    "CommandConfig",
    "CommandRecognizer",
    "ConfigError",
    "Frame",
    "GestureClassifier",
    "GestureError",
    "GestureReading",
    "HandLandmarks",
    "HandTracker",
    "ImageSource",
    "LandmarkError",
    "LandmarkSet",
    "MediaPipeHandTracker",
    "ModelError",
    "RecordingWriter",
    "SourceError",
    "VideoSource",
    "features_from_points",
    "hand_depth_m",
    "hand_features",
    "open_source",
    "pen_px",
    "read_landmark_csv",
    "read_recording",
    "record",
]
