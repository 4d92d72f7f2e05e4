"""The session's strokes: the open stroke as the pen draws it (`StrokeBuffer`) and the eraser
(`erase_at`: points within a radius removed, strokes split where points vanish)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from mission.model import RGB, Stroke


@dataclass
class StrokeBuffer:
    """The open stroke: times (s), pen positions (image pixels) and hand depths (m or None)."""

    t_s: list[float] = field(default_factory=list)
    points_px: list[tuple[float, float]] = field(default_factory=list)
    depth_m: list[float | None] = field(default_factory=list)

    def to_stroke(self, color_rgb: RGB) -> Stroke:
        depth = None
        if self.depth_m and all(d is not None for d in self.depth_m):
            depth = np.asarray(self.depth_m, dtype=float)
        return Stroke(t_s=np.asarray(self.t_s, dtype=float),
                      points_px=np.asarray(self.points_px, dtype=float).reshape(-1, 2),
                      depth_m=depth, color_rgb=color_rgb)


def erase_at(strokes: Sequence[Stroke], at_px: np.ndarray, radius_px: float,
             min_points: int) -> tuple[list[Stroke], int]:
    """`strokes` without their points within `radius_px` of `at_px`, and how many were removed.
    The runs of kept points become strokes of their own; runs shorter than `min_points` go."""
    kept: list[Stroke] = []
    removed = 0
    for s in strokes:
        gone = np.linalg.norm(s.points_px - at_px, axis=1) <= radius_px
        if not gone.any():
            kept.append(s)
            continue
        removed += int(gone.sum())
        idx = np.flatnonzero(~gone)
        if idx.size == 0:
            continue
        breaks = np.flatnonzero(np.diff(idx) > 1) + 1
        for run in np.split(idx, breaks):
            if run.size >= min_points:
                kept.append(Stroke(
                    t_s=s.t_s[run], points_px=s.points_px[run],
                    depth_m=None if s.depth_m is None else s.depth_m[run],
                    color_rgb=s.color_rgb))
    return kept, removed
