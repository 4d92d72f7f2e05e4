"""Test helpers: real hands from the shared data, turned into HandLandmarks."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from gesture.hand import HandLandmarks
from tests.conftest import SHARED_DATA

GESTURE_DATA = SHARED_DATA / "gestures"
PHOTOS = {  # photo -> expected gesture (HaGRID class -> our label8)
    "fist.png": "none", "four.png": "four", "like.png": "thumbs up", "ok.png": "okay",
    "one.png": "one", "palm.png": "five", "peace.png": "two", "rock.png": "rock",
    "three.png": "three", "three2.png": "three",
}


def hand_from_points_px(points_px: np.ndarray, size_px=(640, 480), t_s: float = 0.0,
                        offset_px=(320.0, 240.0)) -> HandLandmarks:
    """A HandLandmarks whose pixel landmarks are `points_px` (21, 2|3) moved by offset_px."""
    p = np.asarray(points_px, dtype=np.float64).copy()
    p[:, 0] += offset_px[0]
    p[:, 1] += offset_px[1]
    w, h = size_px
    norm = p[:, :2] / np.array([w, h], dtype=np.float64)
    z = p[:, 2:3] / w if p.shape[1] == 3 else np.full((21, 1), np.nan)
    return HandLandmarks(np.concatenate([norm, z], axis=1), None, "Right", 0.99, t_s, size_px)


def shared_path(name: str) -> Path:
    return GESTURE_DATA / name
