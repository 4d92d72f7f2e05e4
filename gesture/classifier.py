"""The gesture classifier: a small PyTorch MLP over `gesture.features`, temperature-calibrated.

Model files: `<name>.pt` (a torch state_dict, loaded with `weights_only=True`) next to
`<name>.json` (metadata: classes, feature version, temperature, data files + sha256, metrics).
The committed default lives in `gesture/models/`. Inference is one tiny forward pass (about
0.3 ms per hand on one core, two thirds of it the features); batches go through
`probs_from_points` (probabilities) and `predict_points` (decisions).

The decision applies the model's reject rule (`gesture.reject`, per-class thresholds chosen on
validation data, metadata `reject_thresholds`): a hand whose most probable gesture is below its
class's threshold is read as `none`, with confidence 1 - p(gesture). A model file without
thresholds decides by the most probable class alone.
"""

from __future__ import annotations

import json
import pickle
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from torch import nn

from gesture.datasets import CLASSES
from gesture.errors import ModelError
from gesture.features import FEATURE_DIM, FEATURE_VERSION, features_from_points
from gesture.hand import HandLandmarks
from gesture.reject import NONE, RejectRule

DEFAULT_MODEL = Path(__file__).resolve().parent / "models" / "gesture_mlp.pt"


@dataclass(frozen=True)
class GestureReading:
    """One classified hand. confidence = calibrated probability of `gesture`; probs per class."""

    gesture: str
    confidence: float
    probs: dict[str, float] = field(default_factory=dict)


class GestureNet(nn.Module):
    """Standardize -> Linear/ReLU x2 -> logits. The feature mean/std are buffers of the model."""

    def __init__(self, in_dim: int = FEATURE_DIM, hidden: tuple[int, int] = (128, 64),
                 n_classes: int = len(CLASSES), dropout: float = 0.1) -> None:
        super().__init__()
        self.hidden = tuple(hidden)
        self.register_buffer("mean", torch.zeros(in_dim))
        self.register_buffer("std", torch.ones(in_dim))
        self.body = nn.Sequential(
            nn.Linear(in_dim, hidden[0]), nn.ReLU(), nn.Dropout(dropout),
            nn.Linear(hidden[0], hidden[1]), nn.ReLU(), nn.Dropout(dropout),
            nn.Linear(hidden[1], n_classes))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.body((x - self.mean) / self.std)


class GestureClassifier:
    """Classifies hands into CLASSES ("none" = any other pose) with a calibrated confidence."""

    def __init__(self, net: GestureNet, temperature: float = 1.0,
                 classes: tuple[str, ...] = CLASSES, metadata: dict | None = None,
                 reject: RejectRule | None = None) -> None:
        if temperature <= 0:
            raise ModelError(f"temperature must be > 0, got {temperature}")
        self.net = net.eval()
        self.temperature = float(temperature)
        self.classes = tuple(classes)
        self.metadata = dict(metadata or {})
        self.reject = reject or RejectRule()

    @classmethod
    def load(cls, path: str | Path) -> GestureClassifier:
        path = Path(path)
        meta_path = path.with_suffix(".json")
        try:
            meta = json.loads(meta_path.read_text())
        except OSError as exc:
            raise ModelError(f"model metadata missing: {meta_path} ({exc.strerror})") from exc
        except json.JSONDecodeError as exc:
            raise ModelError(f"model metadata {meta_path} is not JSON: {exc}") from exc
        if meta.get("feature_version") != FEATURE_VERSION:
            raise ModelError(f"{meta_path}: feature version {meta.get('feature_version')!r}, "
                             f"code has {FEATURE_VERSION!r}: retrain the model")
        if tuple(meta.get("classes", ())) != CLASSES:
            raise ModelError(f"{meta_path}: classes {meta.get('classes')} != {list(CLASSES)}")
        try:
            state = torch.load(path, map_location="cpu", weights_only=True)
        except (OSError, RuntimeError, pickle.UnpicklingError, EOFError) as exc:
            raise ModelError(f"cannot load model weights {path}: {exc}") from exc
        net = GestureNet(hidden=tuple(meta.get("hidden", (128, 64))))
        try:
            net.load_state_dict(state)
        except RuntimeError as exc:
            raise ModelError(f"{path}: weights do not fit the network: {exc}") from exc
        try:
            rule = RejectRule.from_json(meta.get("reject_thresholds"))
        except (TypeError, ValueError, AttributeError) as exc:
            raise ModelError(f"{meta_path}: bad reject_thresholds: {exc}") from exc
        return cls(net, float(meta.get("temperature", 1.0)), CLASSES, meta, rule)

    @classmethod
    def load_default(cls) -> GestureClassifier:
        return cls.load(DEFAULT_MODEL)

    def save(self, path: str | Path, metadata: dict) -> None:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        torch.save(self.net.state_dict(), path)
        meta = dict(metadata, classes=list(self.classes), feature_version=FEATURE_VERSION,
                    temperature=self.temperature, hidden=list(self.net.hidden),
                    reject_thresholds=self.reject.to_json())
        path.with_suffix(".json").write_text(json.dumps(meta, indent=2, sort_keys=True) + "\n")
        self.metadata = meta

    def logits_from_features(self, feats: np.ndarray) -> np.ndarray:
        with torch.inference_mode():
            return self.net(torch.from_numpy(np.ascontiguousarray(feats, np.float32))).numpy()

    def probs_from_points(self, points: np.ndarray) -> np.ndarray:
        """(N, n_classes) calibrated probabilities of (N, 21, 2|3) isotropic image points."""
        logits = self.logits_from_features(features_from_points(points)) / self.temperature
        logits -= logits.max(axis=1, keepdims=True)
        e = np.exp(logits)
        return e / e.sum(axis=1, keepdims=True)

    def predict_points(self, points: np.ndarray) -> np.ndarray:
        """(N,) class indices after the reject rule of (N, 21, 2|3) isotropic image points."""
        return self.reject.decide(self.probs_from_points(points))

    def reading_from_probs(self, p: np.ndarray) -> GestureReading:
        """The reading of one hand's probabilities (n_classes,), after the reject rule."""
        k = int(np.argmax(p))
        conf = float(p[k])
        if int(self.reject.decide(p[None])[0]) != k:
            k, conf = NONE, 1.0 - conf
        return GestureReading(self.classes[k], conf,
                              {c: float(v) for c, v in zip(self.classes, p, strict=True)})

    def classify_points(self, points: np.ndarray) -> GestureReading:
        return self.reading_from_probs(self.probs_from_points(points)[0])

    def classify(self, hand: HandLandmarks) -> GestureReading:
        return self.classify_points(hand.landmarks_px())
