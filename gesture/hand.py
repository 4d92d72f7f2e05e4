"""`HandLandmarks`: one tracked hand in one frame, the unit that flows through `gesture`.

Mirror convention (stated once, used everywhere): `handedness` is the hand *as the person owns
it* ("Right" = the operator's right hand), whatever the camera image looks like. MediaPipe's legacy
`mp.solutions.hands` labels hands as if the image were a mirrored selfie view; the tracker
(`gesture.tracking`) converts its label to this convention using the source's `mirrored` flag.
Nothing downstream relies on handedness: features canonicalize the hand's chirality by geometry.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gesture.errors import LandmarkError

N_LANDMARKS = 21
WRIST, THUMB_TIP, INDEX_MCP, INDEX_TIP, MIDDLE_MCP, RING_MCP, PINKY_MCP = 0, 4, 5, 8, 9, 13, 17


@dataclass(frozen=True, eq=False)
class HandLandmarks:
    """One hand in one frame.

    landmarks_norm: (21, 3) MediaPipe normalized image coordinates: x = u / width, y = v / height
        (origin top-left, v down), z = relative depth in the scale of x (NaN column if unknown).
    world_landmarks_m: (21, 3) metric, hand-centred coordinates from MediaPipe, or None.
    handedness: "Left" / "Right" as the person owns the hand (see module docstring), or None.
    score: tracker confidence in [0, 1].
    t_s: timestamp of the frame, seconds (source clock).
    image_size_px: (width, height) of the frame in pixels.
    """

    landmarks_norm: np.ndarray
    world_landmarks_m: np.ndarray | None
    handedness: str | None
    score: float
    t_s: float
    image_size_px: tuple[int, int]

    def __post_init__(self) -> None:
        lm = np.asarray(self.landmarks_norm, dtype=np.float64)
        if lm.shape == (N_LANDMARKS, 2):
            lm = np.concatenate([lm, np.full((N_LANDMARKS, 1), np.nan)], axis=1)
        if lm.shape != (N_LANDMARKS, 3):
            raise LandmarkError(
                f"landmarks_norm must have shape (21, 3) or (21, 2), got {lm.shape}")
        if not np.all(np.isfinite(lm[:, :2])):
            raise LandmarkError("landmarks_norm has NaN/inf x or y values")
        lm.setflags(write=False)
        object.__setattr__(self, "landmarks_norm", lm)
        if self.world_landmarks_m is not None:
            w = np.asarray(self.world_landmarks_m, dtype=np.float64)
            if w.shape != (N_LANDMARKS, 3) or not np.all(np.isfinite(w)):
                raise LandmarkError(f"world_landmarks_m must be finite (21, 3), got {w.shape}")
            w.setflags(write=False)
            object.__setattr__(self, "world_landmarks_m", w)
        if self.handedness not in (None, "Left", "Right"):
            raise LandmarkError(
                f"handedness must be 'Left', 'Right' or None, got {self.handedness!r}")
        w_px, h_px = self.image_size_px
        if w_px <= 0 or h_px <= 0:
            raise LandmarkError(f"image_size_px must be positive, got {self.image_size_px}")
        object.__setattr__(self, "image_size_px", (int(w_px), int(h_px)))

    @property
    def has_z(self) -> bool:
        return bool(np.all(np.isfinite(self.landmarks_norm[:, 2])))

    def landmarks_px(self) -> np.ndarray:
        """(21, 3) in pixels: u, v, and z scaled like u (MediaPipe's z uses the image width)."""
        w_px, h_px = self.image_size_px
        return self.landmarks_norm * np.array([w_px, h_px, w_px], dtype=np.float64)

    def to_json(self) -> dict:
        lm = self.landmarks_norm
        return {
            "t_s": self.t_s,
            "image_size_px": list(self.image_size_px),
            "handedness": self.handedness,
            "score": self.score,
            "landmarks_norm": [[float(v) if np.isfinite(v) else None for v in row] for row in lm],
            "world_landmarks_m": None if self.world_landmarks_m is None
            else self.world_landmarks_m.tolist(),
        }

    @classmethod
    def from_json(cls, obj: dict) -> HandLandmarks:
        try:
            rows = obj["landmarks_norm"]
            lm = np.array([[np.nan if v is None else v for v in r] for r in rows], dtype=np.float64)
            wl = obj.get("world_landmarks_m")
            return cls(
                landmarks_norm=lm,
                world_landmarks_m=None if wl is None else np.asarray(wl, dtype=np.float64),
                handedness=obj.get("handedness"),
                score=float(obj.get("score", 1.0)),
                t_s=float(obj["t_s"]),
                image_size_px=tuple(obj["image_size_px"]),
            )
        except (KeyError, TypeError, ValueError) as exc:
            if isinstance(exc, LandmarkError):
                raise
            raise LandmarkError(f"malformed hand record: {exc!r}") from exc
