"""Hand tracking: the `HandTracker` interface and its MediaPipe Hands implementation.

`MediaPipeHandTracker` wraps the legacy `mp.solutions.hands` API of mediapipe 0.10.21, whose wheel
carries the hand models (`hand_landmark_full.tflite`, `palm_detection_full.tflite`); nothing is
downloaded. Video mode (`static_image_mode=False`) detects the palm once and then tracks the hand
from frame to frame (faster, temporally stable) — use it for cameras and videos; static mode runs
the palm detector on every image — use it for unrelated photos.

Handedness: MediaPipe's label assumes a mirrored (selfie) image. `mirrored=True` says the frames
are selfie views (e.g. a webcam image flipped horizontally for display), then MediaPipe's label is
the person's own hand; with `mirrored=False` (a raw camera frame, a photo) the label is swapped.
`HandLandmarks.handedness` is always the person's own hand.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from gesture.errors import SourceError
from gesture.hand import HandLandmarks


class HandTracker(Protocol):
    """Anything that turns a BGR frame into zero or more hands."""

    def process(self, frame_bgr: np.ndarray, t_s: float) -> list[HandLandmarks]: ...

    def close(self) -> None: ...


class MediaPipeHandTracker:
    """MediaPipe Hands (legacy solution API). Not thread-safe: one tracker per stream."""

    def __init__(self, static_image_mode: bool = False, max_num_hands: int = 1,
                 model_complexity: int = 1, min_detection_confidence: float = 0.5,
                 min_tracking_confidence: float = 0.5, mirrored: bool = False) -> None:
        import mediapipe as mp  # heavy import: only when a tracker is built

        self.static_image_mode = static_image_mode
        self.mirrored = mirrored
        self._hands = mp.solutions.hands.Hands(
            static_image_mode=static_image_mode, max_num_hands=max_num_hands,
            model_complexity=model_complexity,
            min_detection_confidence=min_detection_confidence,
            min_tracking_confidence=min_tracking_confidence)

    def process(self, frame_bgr: np.ndarray, t_s: float) -> list[HandLandmarks]:
        """Hands in one BGR uint8 frame (H, W, 3), best score first."""
        import cv2

        if not isinstance(frame_bgr, np.ndarray) or frame_bgr.ndim != 3 \
                or frame_bgr.shape[2] != 3 or frame_bgr.dtype != np.uint8:
            raise SourceError("frame must be a BGR uint8 array of shape (H, W, 3), got "
                              f"{getattr(frame_bgr, 'shape', type(frame_bgr))}")
        h_px, w_px = frame_bgr.shape[:2]
        rgb = cv2.cvtColor(frame_bgr, cv2.COLOR_BGR2RGB)
        rgb.flags.writeable = False
        res = self._hands.process(rgb)
        if not res.multi_hand_landmarks:
            return []
        worlds = res.multi_hand_world_landmarks or [None] * len(res.multi_hand_landmarks)
        hands = []
        for lms, world, hd in zip(res.multi_hand_landmarks, worlds, res.multi_handedness,
                                  strict=False):
            cls = hd.classification[0]
            label = cls.label if self.mirrored else {"Left": "Right", "Right": "Left"}[cls.label]
            norm = np.array([[p.x, p.y, p.z] for p in lms.landmark], dtype=np.float64)
            wl = None if world is None else np.array(
                [[p.x, p.y, p.z] for p in world.landmark], dtype=np.float64)
            hands.append(HandLandmarks(norm, wl, label, float(cls.score), float(t_s),
                                       (w_px, h_px)))
        hands.sort(key=lambda h: -h.score)
        return hands

    def close(self) -> None:
        self._hands.close()

    def __enter__(self) -> MediaPipeHandTracker:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
