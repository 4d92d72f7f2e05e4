"""Separation that holds whatever the timing, within a lag: for flights the vehicle times itself.

PX4 flies a mission on its own timing (speed caps, corner stops, acceptance), not on the
planner's; the ground station only knows its model of that timing to within some lag. So a
mission is verified for every timing within `lag_s` of the model: two vehicles must be at least
`min_separation_m` apart at every pair of points of their paths whose model times differ by at
most `lag_s`. `lag_s = inf` is the distance between the swept paths (no timing at all); the live
monitor holds the swarm when a vehicle drifts from the model by more than the lag it was verified
with (`gcs_plugin.swarm.fleet`).

Paths are piecewise linear in time: `(t_s (K,), pos (K, 3))`, ENU metres in one frame. Each is
resampled every `spacing_m` of path and every `max_dt_s` of time (its vertices kept), so every
point of a path lies within spacing/2 and within half its sample step in time of a sample; two
samples count when their times differ by at most the lag plus both half steps, and the reported
distance is the closest such pair minus `spacing_m` (both ends' gaps): conservative, never above
the true minimum. Candidate pairs come from one k-d tree over every sample of
every vehicle (`scipy.spatial.cKDTree.query_pairs`), so the cost grows with the number of close
samples, not with the number of vehicle pairs. Pure: no I/O.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from mission.errors import PlanError, SeparationError


@dataclass(frozen=True)
class LaggedSeparationReport:
    """min_separation_m: the smallest distance (conservative) between two vehicles at model
    times within lag_s of each other (inf when no two come within the search radius);
    worst_pair (vehicle ids) and their model times worst_t_s there."""

    min_separation_m: float
    worst_pair: tuple[int, int] | None
    worst_t_s: tuple[float, float] | None
    lag_s: float
    spacing_m: float


def resample_path(t_s: np.ndarray, pos: np.ndarray, spacing_m: float, max_dt_s: float = 0.5
                  ) -> tuple[np.ndarray, np.ndarray]:
    """Samples every `spacing_m` along a timed polyline and every `max_dt_s` of its time, its
    vertices kept: (t (M,), p (M, 3))."""
    t = np.asarray(t_s, dtype=float).reshape(-1)
    p = np.asarray(pos, dtype=float).reshape(-1, 3)
    if len(t) != len(p) or len(t) == 0:
        raise PlanError(f"lagged separation: {len(t)} times for {len(p)} positions")
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(p))):
        raise PlanError("lagged separation: non-finite times or positions")
    if len(t) == 1:
        return t, p
    seg = np.linalg.norm(np.diff(p, axis=0), axis=1)
    n = np.maximum(np.maximum(np.ceil(seg / spacing_m), np.ceil(np.diff(t) / max_dt_s)), 1)
    n = n.astype(int)
    if int(n.sum()) > 5_000_000:
        raise PlanError(f"lagged separation: {int(n.sum())} samples at {spacing_m} m spacing")
    f = np.concatenate([np.arange(k) / k for k in n])
    i = np.repeat(np.arange(len(seg)), n)
    ts = np.concatenate([t[i] + f * (t[i + 1] - t[i]), t[-1:]])
    ps = np.concatenate([p[i] + f[:, None] * (p[i + 1] - p[i]), p[-1:]])
    return ts, ps


def _half_steps(ts: np.ndarray) -> np.ndarray:
    """Per sample, half the larger time step to a neighbour: the time it stands for."""
    if len(ts) < 2:
        return np.zeros(len(ts))
    d = np.diff(ts)
    return 0.5 * np.maximum(np.concatenate([[0.0], d]), np.concatenate([d, [0.0]]))


def check_lagged_separation(paths: Sequence[tuple[np.ndarray, np.ndarray]],
                            min_separation_m: float, lag_s: float,
                            vehicle_ids: Sequence[int] | None = None,
                            spacing_m: float = 0.1,
                            raise_on_violation: bool = True) -> LaggedSeparationReport:
    """Verify `paths` (see module doc); SeparationError names the pair, times and distance."""
    if not (min_separation_m > 0 and spacing_m > 0 and lag_s >= 0):
        raise PlanError(f"lagged separation: need min_separation_m > 0, spacing_m > 0, "
                        f"lag_s >= 0; got {min_separation_m}, {spacing_m}, {lag_s}")
    ids = list(vehicle_ids) if vehicle_ids is not None else list(range(1, len(paths) + 1))
    samples = [resample_path(t, p, spacing_m) for t, p in paths]
    owner = np.concatenate([np.full(len(ts), k) for k, (ts, _) in enumerate(samples)])
    times = np.concatenate([ts for ts, _ in samples])
    half = np.concatenate([_half_steps(ts) for ts, _ in samples])
    pts = np.concatenate([ps for _, ps in samples])
    best = LaggedSeparationReport(math.inf, None, None, lag_s, spacing_m)
    if len(samples) < 2:
        return best
    pairs = cKDTree(pts).query_pairs(min_separation_m + spacing_m, output_type="ndarray")
    if len(pairs):
        a, b = pairs[:, 0], pairs[:, 1]
        keep = (owner[a] != owner[b]) & \
            (np.abs(times[a] - times[b]) <= lag_s + half[a] + half[b])
        a, b = a[keep], b[keep]
        if len(a):
            d = np.linalg.norm(pts[a] - pts[b], axis=1)
            k = int(np.argmin(d))
            i, j = int(a[k]), int(b[k])
            if owner[i] > owner[j]:
                i, j = j, i
            best = LaggedSeparationReport(max(float(d[k]) - spacing_m, 0.0),
                                          (ids[owner[i]], ids[owner[j]]),
                                          (float(times[i]), float(times[j])), lag_s, spacing_m)
    if raise_on_violation and best.min_separation_m < min_separation_m:
        va, vb = best.worst_pair
        ta, tb = best.worst_t_s
        raise SeparationError(
            f"vehicles {va} and {vb} can come {best.min_separation_m:.2f} m apart (limit "
            f"{min_separation_m:g} m) when their timing drifts by up to {lag_s:g} s: vehicle {va} "
            f"at t={ta:.1f} s and vehicle {vb} at t={tb:.1f} s of the mission timing model")
    return best
