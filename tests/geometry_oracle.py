"""Geometry that tests measure with, written independently of the code under test.

`distance_to_polyline(points, vertices)` is brute force over segments, one segment at a time and
by a different construction from `mission.polyline`: a point whose foot on the segment's line
falls inside the segment is at its perpendicular distance, any other is at the nearer end point.
Tests of every package (mission, gcs_plugin, sim_harness, px4) measure path errors with it, and
`tests/mission/test_polyline.py` checks the production helper against it.
"""

from __future__ import annotations

from itertools import pairwise

import numpy as np


def distance_to_polyline(points, vertices) -> np.ndarray:
    """(N,) distance of each point (N, D) to the polyline through `vertices` (M ≥ 1, D)."""
    p = np.asarray(points, dtype=float)
    v = np.asarray(vertices, dtype=float)
    best = np.linalg.norm(p - v[0], axis=1)
    for a, b in pairwise(v):
        to_a, to_b = np.linalg.norm(p - a, axis=1), np.linalg.norm(p - b, axis=1)
        nearer_end = np.minimum(to_a, to_b)
        length = float(np.linalg.norm(b - a))
        if length == 0.0:
            best = np.minimum(best, nearer_end)
            continue
        u = (b - a) / length
        along = (p - a) @ u
        perp = np.linalg.norm((p - a) - along[:, None] * u, axis=1)
        inside = (along >= 0.0) & (along <= length)
        best = np.minimum(best, np.where(inside, perp, nearer_end))
    return best
