"""Equidistant resampling of a polyline along its arc length.

The polyline of length L is cut into n = ceil(L / spacing) equal pieces, so every spacing is
exactly L / n ≤ `spacing_m`, both end points are kept and the arc length of the result never
exceeds the input's (it equals it for straight runs; corners falling between samples are cut
by at most spacing/2).

The point count is checked before anything is allocated: more than `MAX_RESAMPLED_POINTS`
(one million, ~24 MB per (M, 3) array, several such arrays per stroke downstream) is a
DrawingError naming the length, the spacing and the count — a typo such as a spacing of 1e-9 m
or a canvas 1e9 m wide is refused in milliseconds instead of exhausting memory.
"""

from __future__ import annotations

import math

import numpy as np

from mission.errors import DrawingError

#: Most samples one resampled polyline may have (see the module docstring).
MAX_RESAMPLED_POINTS = 1_000_000


def arc_length(points: np.ndarray) -> np.ndarray:
    """Cumulative arc length (N,) of a polyline (N, D), starting at 0."""
    p = np.asarray(points, dtype=float)
    seg = np.linalg.norm(np.diff(p, axis=0), axis=1)
    return np.concatenate([[0.0], np.cumsum(seg)])


def resample_equidistant(points: np.ndarray, spacing_m: float,
                         extra: np.ndarray | None = None,
                         max_points: int = MAX_RESAMPLED_POINTS,
                         ) -> tuple[np.ndarray, np.ndarray | None]:
    """Resample `points` (N, D) at equal arc-length steps of at most `spacing_m`.

    `extra` (N,) or (N, K) values riding along (e.g. depth) are interpolated at the same arc
    lengths. Returns (points (M, D), extra (M, ...) or None). Raises DrawingError on a
    polyline with zero or non-finite length and when M would exceed `max_points`.
    """
    p = np.asarray(points, dtype=float)
    if p.ndim != 2 or len(p) < 2:
        raise DrawingError(f"resampling needs a polyline of at least 2 points, got {p.shape}")
    if not (spacing_m > 0 and math.isfinite(spacing_m)):
        raise DrawingError(f"spacing_m must be a finite number > 0, got {spacing_m!r}")
    s = arc_length(p)
    total = s[-1]
    if not math.isfinite(total):
        raise DrawingError(f"polyline length is not finite ({total!r} m)")
    if not total > 0:
        raise DrawingError("polyline has zero length (all points equal)")
    if total / spacing_m > max_points:
        raise DrawingError(f"resampling {total:.6g} m every {spacing_m:g} m would make "
                           f"{total / spacing_m:.3g} points, more than the limit of {max_points:,}"
                           f"; use a larger spacing or a smaller canvas")
    # keep only points that advance, so that np.interp sees increasing abscissae
    adv = np.concatenate([[True], np.diff(s) > 0])
    s_u, p_u = s[adv], p[adv]
    n = max(1, int(np.ceil(total / spacing_m - 1e-9)))
    s_new = np.linspace(0.0, total, n + 1)
    out = np.column_stack([np.interp(s_new, s_u, p_u[:, k]) for k in range(p.shape[1])])
    ex = None
    if extra is not None:
        e = np.asarray(extra, dtype=float)[adv]
        if e.ndim == 1:
            ex = np.interp(s_new, s_u, e)
        else:
            ex = np.column_stack([np.interp(s_new, s_u, e[:, k]) for k in range(e.shape[1])])
    return out, ex


def drop_jitter(points: np.ndarray, min_step_m: float) -> np.ndarray:
    """Indices of the points that moved at least `min_step_m` from the previous kept one.

    A pen dead-band applied before arc-length resampling: where the hand barely moves (the
    start and end of a stroke), tracking noise would otherwise add zig-zag arc length and the
    resampled path would get kinks a multirotor must crawl through. The first and last points
    are always kept (the last replaces the previous kept point if it is closer than the step).
    """
    p = np.asarray(points, dtype=float)
    if len(p) < 2:
        return np.arange(len(p))
    pts = p.tolist()
    keep = [0]
    last = pts[0]
    for i in range(1, len(pts)):
        if math.dist(pts[i], last) >= min_step_m:
            keep.append(i)
            last = pts[i]
    end = len(pts) - 1
    if keep[-1] != end:
        if len(keep) > 1 and math.dist(pts[end], pts[keep[-2]]) >= min_step_m \
                and math.dist(pts[end], pts[keep[-1]]) < min_step_m:
            keep[-1] = end
        else:
            keep.append(end)
    return np.asarray(keep, dtype=np.int64)
