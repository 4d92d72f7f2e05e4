"""Drawing validation and erasing (pixel frame: u right, v down, origin top-left)."""

from __future__ import annotations

import numpy as np

from mission.errors import DrawingError
from mission.model import Drawing, Stroke
from mission.polyline import distance_to_polyline


def validate_stroke(stroke: Stroke, image_size_px: tuple[int, int], index: int = 0) -> None:
    """Raise DrawingError naming stroke `index` and the point if `stroke` is malformed.

    A stroke needs at least 2 points, finite values, non-decreasing times, points inside the
    image [0, W] × [0, H], matching array lengths, a positive depth and a colour in 0..255.
    """
    where = f"stroke {index}"
    t, p = stroke.t_s, stroke.points_px
    if t.ndim != 1 or p.ndim != 2 or p.shape[1] != 2:
        raise DrawingError(f"{where}: t_s must be (N,) and points_px (N, 2), got {t.shape} and "
                           f"{p.shape}")
    if len(t) != len(p):
        raise DrawingError(f"{where}: {len(t)} timestamps but {len(p)} points")
    if len(t) < 2:
        raise DrawingError(f"{where}: needs at least 2 points, has {len(t)}")
    _finite(where, "t_s", t)
    _finite(where, "points_px", p)
    back = np.flatnonzero(np.diff(t) < 0)
    if back.size:
        i = int(back[0]) + 1
        raise DrawingError(f"{where}, point {i}: timestamp goes backwards "
                           f"({t[i - 1]:.6g} s → {t[i]:.6g} s)")
    w, h = image_size_px
    outside = np.flatnonzero((p[:, 0] < 0) | (p[:, 0] > w) | (p[:, 1] < 0) | (p[:, 1] > h))
    if outside.size:
        i = int(outside[0])
        raise DrawingError(f"{where}, point {i}: ({p[i, 0]:.6g}, {p[i, 1]:.6g}) px is outside "
                           f"the {w}×{h} image")
    if stroke.depth_m is not None:
        d = stroke.depth_m
        if d.shape != t.shape:
            raise DrawingError(f"{where}: depth_m has shape {d.shape}, expected {t.shape}")
        _finite(where, "depth_m", d)
        bad = np.flatnonzero(d <= 0)
        if bad.size:
            raise DrawingError(f"{where}, point {int(bad[0])}: depth_m must be > 0, got "
                               f"{d[bad[0]]:.6g}")
    c = stroke.color_rgb
    if len(c) != 3 or any(not (isinstance(x, int | np.integer) and 0 <= x <= 255) for x in c):
        raise DrawingError(f"{where}: color_rgb must be three integers 0..255, got {c!r}")


def validate_drawing(drawing: Drawing) -> None:
    """Raise DrawingError if the drawing or any stroke is malformed (see `validate_stroke`)."""
    size = drawing.image_size_px
    if len(size) != 2 or not all(isinstance(x, int | np.integer) and x > 0 for x in size):
        raise DrawingError(f"image_size_px must be two positive integers, got {size!r}")
    if not drawing.strokes:
        raise DrawingError("drawing has no strokes")
    for i, s in enumerate(drawing.strokes):
        validate_stroke(s, size, i)


def _finite(where: str, name: str, a: np.ndarray) -> None:
    bad = np.flatnonzero(~np.isfinite(a).reshape(len(a), -1).all(axis=1))
    if bad.size:
        raise DrawingError(f"{where}, point {int(bad[0])}: {name} is not finite")


def erase(drawing: Drawing, eraser_px: np.ndarray, radius_px: float) -> Drawing:
    """Remove the parts of strokes within `radius_px` of the eraser path (M, 2) pixels.

    A stroke crossed by the eraser is split into the pieces outside the radius; pieces with
    fewer than 2 points are dropped. Returns a new Drawing; the input is not modified.
    """
    e = np.asarray(eraser_px, dtype=float).reshape(-1, 2)
    if not len(e) or not np.isfinite(e).all() or not radius_px > 0:
        raise DrawingError("eraser path must be one or more finite points and radius_px > 0")
    kept: list[Stroke] = []
    for s in drawing.strokes:
        keep = distance_to_polyline(s.points_px, e) > radius_px
        if keep.all():
            kept.append(s)
            continue
        edges = np.diff(np.concatenate([[0], keep.astype(np.int8), [0]]))
        starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
        for a, b in zip(starts, ends, strict=True):
            if b - a < 2:
                continue
            kept.append(Stroke(
                t_s=s.t_s[a:b], points_px=s.points_px[a:b],
                depth_m=None if s.depth_m is None else s.depth_m[a:b], color_rgb=s.color_rgb))
    return Drawing(image_size_px=drawing.image_size_px, strokes=tuple(kept))
