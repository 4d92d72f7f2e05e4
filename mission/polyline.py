"""Distance of points to a polyline, in 2-D or 3-D: the one home of this job in the ground station.

- `distance_to_polyline(points, vertices)`: (N,) distance of each point to the closest point of
  the polyline through `vertices` (M, D): the segments between consecutive vertices (a
  zero-length segment is its point; a single vertex is a point).
- `nearest_on_polyline(points, vertices)`: the same distance with the nearest point itself and
  the index of its segment (for directions away from a wall).
- `segment_distance(points, a, b)`: (N,) distance of point i to the segment a[i]→b[i] (paired
  rows), for callers that already know which segment each point belongs to.

Vectorised numpy over blocks of `BLOCK` points × `BLOCK` segments, so memory stays bounded for
any size (a few MB of temporaries), and blocks of segments whose bounding box is farther than the
points' best distance so far are skipped (exact). Same units as the input. Pure; raises
`PlanError` on malformed input.
"""

from __future__ import annotations

import numpy as np

from mission.errors import PlanError

#: points and segments per block: BLOCK² pairs (a few D-vectors of float64 each) at a time
BLOCK = 256


def _as_points(a: np.ndarray, what: str) -> np.ndarray:
    p = np.asarray(a, dtype=float)
    if p.ndim != 2:
        raise PlanError(f"{what}: expected an (N, D) array, got shape {p.shape}")
    if not np.isfinite(p).all():
        raise PlanError(f"{what}: not finite at row {int(np.flatnonzero(~np.isfinite(p))[0])}")
    return p


def _block_nearest(p: np.ndarray, a: np.ndarray, ab: np.ndarray,
                   inv_len2: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For points p (P, D) and segments a→a+ab (S, D): each point's smallest squared distance,
    the index of that segment and the fraction t along it, all (P,)."""
    rel = p[:, None, :] - a[None, :, :]
    t = np.clip(np.einsum("psd,sd->ps", rel, ab) * inv_len2, 0.0, 1.0)
    rel -= t[..., None] * ab[None, :, :]
    d2 = np.einsum("psd,psd->ps", rel, rel)
    k = np.argmin(d2, axis=1)
    rows = np.arange(len(p))
    return d2[rows, k], k, t[rows, k]


def _box_gap2(lo: np.ndarray, hi: np.ndarray, los: np.ndarray, his: np.ndarray) -> np.ndarray:
    """Squared distance between the box [lo, hi] and each of the boxes [los[k], his[k]]."""
    gap = np.maximum(np.maximum(los - hi, lo - his), 0.0)
    return np.einsum("kd,kd->k", gap, gap)


def _checked(points: np.ndarray, vertices: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    p = _as_points(points, "points")
    v = _as_points(vertices, "polyline vertices")
    if len(v) == 0:
        raise PlanError("polyline vertices: needs at least 1 vertex, got 0")
    if p.shape[1] != v.shape[1]:
        raise PlanError(f"points are {p.shape[1]}-D but the polyline is {v.shape[1]}-D")
    return p, v


def _scan(p: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(squared distance, segment index, fraction along it) of each point's nearest point, over
    blocks of `BLOCK` points × `BLOCK` segments: for each block of points the blocks of segments
    are visited nearest bounding box first and skipped once their box is farther than every
    point's best so far (exact: the box distance is a lower bound). Needs ≥ 2 vertices."""
    a, ab = v[:-1], np.diff(v, axis=0)
    len2 = np.einsum("sd,sd->s", ab, ab)
    # a segment shorter than ~1e-154 m is a point (1/len2 would overflow to inf, and 0·inf is NaN)
    inv_len2 = np.divide(1.0, len2, out=np.zeros_like(len2), where=len2 > np.finfo(float).tiny)
    starts = np.arange(0, len(a), BLOCK)
    seg_lo = np.minimum.reduceat(np.minimum(a, v[1:]), starts)
    seg_hi = np.maximum.reduceat(np.maximum(a, v[1:]), starts)
    best2, seg, frac = np.full(len(p), np.inf), np.zeros(len(p), np.int64), np.zeros(len(p))
    for i in range(0, len(p), BLOCK):
        rows = slice(i, i + BLOCK)
        pp = p[rows]
        gap2 = _box_gap2(pp.min(axis=0), pp.max(axis=0), seg_lo, seg_hi)
        for k in np.argsort(gap2, kind="stable"):
            if gap2[k] > best2[rows].max():
                break
            s = slice(starts[k], starts[k] + BLOCK)
            d2, kk, t = _block_nearest(pp, a[s], ab[s], inv_len2[s])
            better = d2 < best2[rows]
            best2[rows] = np.where(better, d2, best2[rows])
            seg[rows] = np.where(better, kk + starts[k], seg[rows])
            frac[rows] = np.where(better, t, frac[rows])
    return best2, seg, frac


def distance_to_polyline(points: np.ndarray, vertices: np.ndarray) -> np.ndarray:
    """(N,) distance of each point (N, D) to the polyline through `vertices` (M ≥ 1, D)."""
    p, v = _checked(points, vertices)
    if len(v) == 1 or len(p) == 0:
        return np.linalg.norm(p - v[0], axis=1)
    return np.sqrt(_scan(p, v)[0])


def nearest_on_polyline(points: np.ndarray,
                        vertices: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Each point's nearest point of the polyline: (distance (N,), that point (N, D), index of
    its segment (N,), i.e. it lies on vertices[k] → vertices[k + 1]; 0 for a single vertex)."""
    p, v = _checked(points, vertices)
    if len(v) == 1 or len(p) == 0:
        return (np.linalg.norm(p - v[0], axis=1), np.broadcast_to(v[0], p.shape).copy(),
                np.zeros(len(p), np.int64))
    d2, k, t = _scan(p, v)
    return np.sqrt(d2), v[k] + t[:, None] * (v[k + 1] - v[k]), k


def segment_distance(points: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(N,) distance of points[i] to the segment a[i]→b[i] (all (N, D); a == b is a point)."""
    p, a, b = (np.asarray(x, dtype=float) for x in (points, a, b))
    if not p.shape == a.shape == b.shape or p.ndim != 2:
        raise PlanError(f"points, a and b must be (N, D) alike, got {p.shape}, {a.shape}, "
                        f"{b.shape}")
    ab = b - a
    len2 = np.einsum("nd,nd->n", ab, ab)
    # a segment shorter than ~1e-154 m is a point (1/len2 would overflow to inf, and 0·inf is NaN)
    inv_len2 = np.divide(1.0, len2, out=np.zeros_like(len2), where=len2 > np.finfo(float).tiny)
    t = np.clip(np.einsum("nd,nd->n", p - a, ab) * inv_len2, 0.0, 1.0)
    return np.linalg.norm(p - (a + t[:, None] * ab), axis=1)
