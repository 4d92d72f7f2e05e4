"""The project's drawing JSON (image size, strokes with t_s, points, depth and colour) as the
session journals a confirmed drawing and replay reads it back."""

from __future__ import annotations

import numpy as np

from gcs_plugin.errors import SessionError
from mission.model import DEFAULT_COLOR_RGB, Drawing, Stroke


def drawing_to_json(drawing: Drawing) -> dict:
    """The project's drawing JSON: image size, strokes with t_s, points, depth and colour."""
    strokes = []
    for s in drawing.strokes:
        d: dict = {"t_s": s.t_s.tolist(), "points_px": s.points_px.tolist(),
                   "color_rgb": list(s.color_rgb)}
        if s.depth_m is not None:
            d["depth_m"] = s.depth_m.tolist()
        strokes.append(d)
    return {"image_size_px": list(drawing.image_size_px), "strokes": strokes}


def drawing_from_json(d: dict) -> Drawing:
    try:
        size = tuple(int(v) for v in d["image_size_px"])
        strokes = tuple(
            Stroke(t_s=np.asarray(s["t_s"], dtype=float),
                   points_px=np.asarray(s["points_px"], dtype=float).reshape(-1, 2),
                   depth_m=None if s.get("depth_m") is None else np.asarray(s["depth_m"], float),
                   color_rgb=tuple(s.get("color_rgb", DEFAULT_COLOR_RGB)))
            for s in d["strokes"])
    except (KeyError, TypeError, ValueError) as exc:
        raise SessionError(f"malformed drawing record: {exc!r}") from exc
    return Drawing(image_size_px=size, strokes=strokes)  # type: ignore[arg-type]
