"""Distance of points to a polyline, in 2-D or 3-D: the one home of this job in the ground station.

- `distance_to_polyline(points, vertices)`: (N,) distance of each point to the closest point of
  the polyline through `vertices` (M, D): the segments between consecutive vertices (a
  zero-length segment is its point; a single vertex is a point).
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


def _segment_sq_dist(p: np.ndarray, a: np.ndarray, ab: np.ndarray,
                     inv_len2: np.ndarray) -> np.ndarray:
    """(P, S) squared distance of points p (P, D) to segments a→a+ab (S, D)."""
    rel = p[:, None, :] - a[None, :, :]
    t = np.clip(np.einsum("psd,sd->ps", rel, ab) * inv_len2, 0.0, 1.0)
    rel -= t[..., None] * ab[None, :, :]
    return np.einsum("psd,psd->ps", rel, rel)


def _box_gap2(lo: np.ndarray, hi: np.ndarray, los: np.ndarray, his: np.ndarray) -> np.ndarray:
    """Squared distance between the box [lo, hi] and each of the boxes [los[k], his[k]]."""
    gap = np.maximum(np.maximum(los - hi, lo - his), 0.0)
    return np.einsum("kd,kd->k", gap, gap)


def distance_to_polyline(points: np.ndarray, vertices: np.ndarray) -> np.ndarray:
    """(N,) distance of each point (N, D) to the polyline through `vertices` (M ≥ 1, D).

    Blocks of `BLOCK` points × `BLOCK` segments; for each block of points the blocks of segments
    are visited nearest bounding box first and skipped once their box is farther than every
    point's best distance so far (exact: the box distance is a lower bound)."""
    p = _as_points(points, "points")
    v = _as_points(vertices, "polyline vertices")
    if len(v) == 0:
        raise PlanError("polyline vertices: needs at least 1 vertex, got 0")
    if p.shape[1] != v.shape[1]:
        raise PlanError(f"points are {p.shape[1]}-D but the polyline is {v.shape[1]}-D")
    if len(v) == 1 or len(p) == 0:
        return np.linalg.norm(p - v[0], axis=1)
    a, ab = v[:-1], np.diff(v, axis=0)
    len2 = np.einsum("sd,sd->s", ab, ab)
    inv_len2 = np.divide(1.0, len2, out=np.zeros_like(len2), where=len2 > 0)
    starts = np.arange(0, len(a), BLOCK)
    seg_lo = np.minimum.reduceat(np.minimum(a, v[1:]), starts)
    seg_hi = np.maximum.reduceat(np.maximum(a, v[1:]), starts)
    best2 = np.full(len(p), np.inf)
    for i in range(0, len(p), BLOCK):
        pp, b2 = p[i:i + BLOCK], best2[i:i + BLOCK]  # b2: a view, updated in place
        gap2 = _box_gap2(pp.min(axis=0), pp.max(axis=0), seg_lo, seg_hi)
        for k in np.argsort(gap2, kind="stable"):
            if gap2[k] > b2.max():
                break
            s = slice(starts[k], starts[k] + BLOCK)
            np.minimum(b2, _segment_sq_dist(pp, a[s], ab[s], inv_len2[s]).min(axis=1), out=b2)
    return np.sqrt(best2)


def segment_distance(points: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(N,) distance of points[i] to the segment a[i]→b[i] (all (N, D); a == b is a point)."""
    p, a, b = (np.asarray(x, dtype=float) for x in (points, a, b))
    if not p.shape == a.shape == b.shape or p.ndim != 2:
        raise PlanError(f"points, a and b must be (N, D) alike, got {p.shape}, {a.shape}, "
                        f"{b.shape}")
    ab = b - a
    len2 = np.einsum("nd,nd->n", ab, ab)
    inv_len2 = np.divide(1.0, len2, out=np.zeros_like(len2), where=len2 > 0)
    t = np.clip(np.einsum("nd,nd->n", p - a, ab) * inv_len2, 0.0, 1.0)
    return np.linalg.norm(p - (a + t[:, None] * ab), axis=1)
