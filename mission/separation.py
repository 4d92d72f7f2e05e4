"""Verification of a swarm plan's separation, independent of the planner that made it.

What is checked, for trajectories taken as piecewise linear in time (a drone holds its first
position before its first sample and its last position after its last one):

- the minimum distance between every two drones over all time, *between* samples too: on a common
  grid the relative motion of two drones over one step is linear, and the closest approach of a
  linear relative motion has a closed form; candidate pairs per step come from a k-d tree over
  the step's midpoints (a pair can only be closest if its midpoints are within the nearest
  midpoint distance plus the longest step travelled), so a step costs O(N log N);
- trajectories whose samples are not on the grid are compared to their grid resampling: both are
  piecewise linear, so their largest gap is reached at a trajectory's own sample, and that gap
  e_i is subtracted from every distance involving drone i (conservative, exact when on the grid);
- the clearance to each obstacle: signed distances are 1-Lipschitz, so along a step of length L
  with end values d0, d1 the clearance is at least (d0 + d1 − L)/2; steps where that bound falls
  below the required clearance are bisected until they are shorter than `tolerance_m`. The
  reported clearance is the smallest value sampled so; where it is above the limit, the bound
  proves the true minimum is above the limit too (to within `tolerance_m`).

A result below `min_separation_m` or `obstacle_clearance_m` raises `SeparationError` naming the
two vehicles (or the vehicle and the obstacle), the time, the value and the limit. Defaults:
1.5 m outdoors (`OUTDOOR_MIN_SEPARATION_M`), 0.3 m indoors (`INDOOR_MIN_SEPARATION_M`). Vehicles
are named by `vehicle_ids` (default 1..N, the pipeline's ids).

This module does not import the planner (`mission.deconflict`); it shares only the obstacle
shapes of `mission.obstacles`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from mission.errors import PlanError, SeparationError
from mission.model import Trajectory
from mission.obstacles import Obstacle

OUTDOOR_MIN_SEPARATION_M = 1.5
INDOOR_MIN_SEPARATION_M = 0.3


@dataclass(frozen=True)
class SeparationReport:
    """The verified minimum distances of a plan.

    min_separation_m: smallest drone-to-drone distance over all time (inf with fewer than 2).
    worst_pair: the two vehicle ids at that distance, and worst_t_s the time (s from plan start).
    min_obstacle_clearance_m: smallest signed distance of a drone to an obstacle surface (inf
    without obstacles); worst_obstacle = (vehicle id, obstacle index) at worst_obstacle_t_s.
    resample_error_m: the largest gap between a trajectory and its grid resampling (subtracted).
    """

    min_separation_m: float
    worst_pair: tuple[int, int] | None
    worst_t_s: float | None
    min_obstacle_clearance_m: float
    worst_obstacle: tuple[int, int] | None
    worst_obstacle_t_s: float | None
    resample_error_m: float


def _closest_approach(r0: np.ndarray, r1: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Min over s in [0, 1] of |r0 + s (r1 - r0)| for (P, 3) rows; returns (distance, s)."""
    w = r1 - r0
    ww = np.einsum("ij,ij->i", w, w)
    s = np.where(ww > 0, -np.einsum("ij,ij->i", r0, w) / np.where(ww > 0, ww, 1.0), 0.0)
    s = np.clip(s, 0.0, 1.0)
    return np.linalg.norm(r0 + s[:, None] * w, axis=1), s


def _segment_clearance(ob: Obstacle, a: np.ndarray, b: np.ndarray, da: np.ndarray,
                       db: np.ndarray, limit: float, tol: float
                       ) -> tuple[np.ndarray, np.ndarray]:
    """Smallest sampled clearance on each segment a→b (refined where it could dip below limit).

    Returns (value (M,), parameter s in [0, 1] of that value along the segment).
    """
    best = np.minimum(da, db)
    best_s = np.where(da <= db, 0.0, 1.0)
    seg = np.arange(len(a))
    lo_s, hi_s = np.zeros(len(a)), np.ones(len(a))
    d_lo, d_hi = da.copy(), db.copy()
    length = np.linalg.norm(b - a, axis=1)
    todo = (d_lo + d_hi - length) / 2.0 < limit
    seg, lo_s, hi_s, d_lo, d_hi = seg[todo], lo_s[todo], hi_s[todo], d_lo[todo], d_hi[todo]
    while len(seg):
        sub_len = length[seg] * (hi_s - lo_s)
        mid_s = 0.5 * (lo_s + hi_s)
        p = a[seg] + mid_s[:, None] * (b[seg] - a[seg])
        d_mid, _ = ob.distance_and_normal(p)
        better = d_mid < best[seg]
        np.minimum.at(best, seg, d_mid)
        # remember where (only exact for the segment whose minimum this is)
        best_s[seg[better]] = mid_s[better]
        half = sub_len / 2.0
        keep_left = ((d_lo + d_mid - half) / 2.0 < limit) & (half > tol)
        keep_right = ((d_mid + d_hi - half) / 2.0 < limit) & (half > tol)
        seg = np.concatenate([seg[keep_left], seg[keep_right]])
        lo_s, hi_s = (np.concatenate([lo_s[keep_left], mid_s[keep_right]]),
                      np.concatenate([mid_s[keep_left], hi_s[keep_right]]))
        d_lo, d_hi = (np.concatenate([d_lo[keep_left], d_mid[keep_right]]),
                      np.concatenate([d_mid[keep_left], d_hi[keep_right]]))
    return best, best_s


def _closest_pair_on_step(a: np.ndarray, b: np.ndarray, err: np.ndarray, e_max: float
                          ) -> tuple[float, int, int, float] | None:
    """The closest pair over one step a → b: (distance − gaps, i, j, s in [0, 1]), or None.

    Candidates come from a k-d tree over the step's midpoints (see the module docstring).
    """
    mid = 0.5 * (a + b)
    step = np.linalg.norm(b - a, axis=1)
    tree = cKDTree(mid)
    dnn, _ = tree.query(mid, k=2)
    radius = float(dnn[:, 1].min()) + float(step.max()) + 2.0 * e_max + 1e-9
    pairs = tree.query_pairs(radius, output_type="ndarray")
    if not len(pairs):
        return None
    i, j = pairs[:, 0], pairs[:, 1]
    dist, s = _closest_approach(a[i] - a[j], b[i] - b[j])
    dist = dist - err[i] - err[j]
    m = int(np.argmin(dist))
    return float(dist[m]), int(i[m]), int(j[m]), float(s[m])


def _check_grid_inputs(t: np.ndarray, n: int, min_separation_m: float,
                       vehicle_ids: Sequence[int] | None) -> list[int]:
    """Raise PlanError for a bad grid or limit; return the vehicle ids (default 1..N)."""
    if t.ndim != 1 or len(t) < 1 or np.any(np.diff(t) <= 0):
        raise PlanError("separation: t_s must be a non-empty, strictly increasing 1-D array")
    if not (math.isfinite(min_separation_m) and min_separation_m >= 0):
        raise PlanError(f"separation: min_separation_m must be >= 0, got {min_separation_m!r}")
    ids = list(range(1, n + 1)) if vehicle_ids is None else [int(v) for v in vehicle_ids]
    if len(ids) != n:
        raise PlanError(f"separation: {len(ids)} vehicle ids for {n} vehicles")
    return ids


def check_separation_grid(
    t_s: np.ndarray,
    positions_at: Callable[[int], np.ndarray],
    n_vehicles: int,
    min_separation_m: float = OUTDOOR_MIN_SEPARATION_M,
    obstacles: Sequence[Obstacle] = (),
    obstacle_clearance_m: float = 0.0,
    resample_error_m: np.ndarray | None = None,
    vehicle_ids: Sequence[int] | None = None,
    tolerance_m: float = 1e-3,
    raise_on_violation: bool = True,
) -> SeparationReport:
    """Check positions given on a grid: positions_at(k) → (N, 3) ENU metres at t_s[k].

    Streams over time (positions_at is called once per k, in order); memory O(N + pairs).
    resample_error_m (N,): per-drone bound on the gap between the true path and the grid path.
    """
    t = np.asarray(t_s, dtype=float)
    n = int(n_vehicles)
    ids = _check_grid_inputs(t, n, min_separation_m, vehicle_ids)
    err = np.zeros(n) if resample_error_m is None else np.asarray(resample_error_m, dtype=float)
    e_max = float(err.max()) if n else 0.0
    obstacles = tuple(obstacles)
    best, best_pair, best_t = math.inf, None, None  # pair: (id, id) at best_t
    ob_best, ob_worst, ob_t = math.inf, None, None  # worst: (id, obstacle index) at ob_t
    a = _positions(positions_at, 0, n)
    d_a = [ob.distance_and_normal(a)[0] for ob in obstacles]
    # a single instant: the distances at that instant
    for k in [0] if len(t) == 1 else range(1, len(t)):
        b = a if len(t) == 1 else _positions(positions_at, k, n)
        t0, t1 = t[max(k - 1, 0)], t[k]
        closest = _closest_pair_on_step(a, b, err, e_max) if n >= 2 else None
        if closest is not None and closest[0] < best:
            best, i, j, s = closest
            best_pair, best_t = (ids[i], ids[j]), float(t0 + s * (t1 - t0))
        d_b = [ob.distance_and_normal(b)[0] for ob in obstacles]
        for o, ob in enumerate(obstacles):
            val, s = _segment_clearance(ob, a, b, d_a[o], d_b[o],
                                        float(obstacle_clearance_m + e_max), tolerance_m)
            val = val - err
            m = int(np.argmin(val))
            if val[m] < ob_best:
                ob_best, ob_worst = float(val[m]), (ids[m], o)
                ob_t = float(t0 + s[m] * (t1 - t0))
        a, d_a = b, d_b
    report = SeparationReport(best, best_pair, best_t, ob_best, ob_worst, ob_t, e_max)
    if raise_on_violation:
        raise_if_violated(report, min_separation_m, obstacle_clearance_m, obstacles)
    return report


def raise_if_violated(report: SeparationReport, min_separation_m: float,
                      obstacle_clearance_m: float, obstacles: Sequence[Obstacle] = ()) -> None:
    """Raise SeparationError when the report is below either limit."""
    if report.worst_pair is not None and report.min_separation_m < min_separation_m:
        va, vb = report.worst_pair
        raise SeparationError(
            f"separation: vehicles {va} and {vb} come {report.min_separation_m:.3f} m apart at "
            f"t={report.worst_t_s:.2f} s (minimum {min_separation_m} m)",
            check="separation", vehicle_id=va, t_s=report.worst_t_s,
            value=report.min_separation_m, limit=min_separation_m,
        )
    if report.worst_obstacle is not None and report.min_obstacle_clearance_m < obstacle_clearance_m:
        v, o = report.worst_obstacle
        what = obstacles[o].describe() if o < len(obstacles) else f"obstacle {o}"
        raise SeparationError(
            f"separation: vehicle {v} comes {report.min_obstacle_clearance_m:.3f} m from obstacle "
            f"{o} ({what}) at t={report.worst_obstacle_t_s:.2f} s "
            f"(clearance {obstacle_clearance_m} m)",
            check="obstacle_clearance", vehicle_id=v, t_s=report.worst_obstacle_t_s,
            value=report.min_obstacle_clearance_m, limit=obstacle_clearance_m,
        )


def _positions(positions_at: Callable[[int], np.ndarray], k: int, n: int) -> np.ndarray:
    p = np.asarray(positions_at(k), dtype=float)
    if p.shape != (n, 3) or not np.all(np.isfinite(p)):
        raise PlanError(f"separation: positions at step {k} must be finite ({n}, 3), got {p.shape}")
    return p


def resample_on_grid(traj: Trajectory, t_grid: np.ndarray) -> tuple[np.ndarray, float]:
    """Positions (T, 3) of `traj` on `t_grid` (holding outside its span) and the gap bound e.

    e = max over the trajectory's own samples of |p(t_k) − grid path(t_k)|: both paths are
    piecewise linear in time, their difference is too, and it is zero at the grid times, so its
    maximum is at one of the trajectory's samples.
    """
    t, p = traj.t_s, traj.pos_enu_m
    grid = np.column_stack([np.interp(t_grid, t, p[:, d]) for d in range(3)])
    back = np.column_stack([np.interp(t, t_grid, grid[:, d]) for d in range(3)])
    inside = (t >= t_grid[0]) & (t <= t_grid[-1])
    e = float(np.linalg.norm(p[inside] - back[inside], axis=1).max()) if np.any(inside) else 0.0
    return grid, e


def check_separation(
    trajectories: Sequence[Trajectory],
    min_separation_m: float = OUTDOOR_MIN_SEPARATION_M,
    obstacles: Sequence[Obstacle] = (),
    obstacle_clearance_m: float = 0.0,
    dt_s: float = 0.1,
    vehicle_ids: Sequence[int] | None = None,
    raise_on_violation: bool = True,
) -> SeparationReport:
    """Verify a list of trajectories (see the module docstring); raises SeparationError."""
    if not trajectories:
        raise PlanError("separation: no trajectories")
    if not dt_s > 0:
        raise PlanError(f"separation: dt_s must be > 0, got {dt_s!r}")
    for i, tr in enumerate(trajectories):
        if len(tr) == 0:
            raise PlanError(f"separation: trajectory {i} is empty")
        if not np.all(np.isfinite(tr.pos_enu_m)) or not np.all(np.isfinite(tr.t_s)):
            raise PlanError(f"separation: trajectory {i} has non-finite values")
    t0 = min(float(tr.t_s[0]) for tr in trajectories)
    t1 = max(float(tr.t_s[-1]) for tr in trajectories)
    steps = max(math.ceil((t1 - t0) / dt_s - 1e-9), 0)
    grid_t = t0 + dt_s * np.arange(steps + 1)  # covers [t0, t1]; drones hold after their end
    n = len(trajectories)
    pos = np.empty((len(grid_t), n, 3))
    err = np.zeros(n)
    for i, tr in enumerate(trajectories):
        pos[:, i, :], err[i] = resample_on_grid(tr, grid_t)
    return check_separation_grid(
        grid_t, lambda k: pos[k], n, min_separation_m, obstacles, obstacle_clearance_m,
        resample_error_m=err, vehicle_ids=vehicle_ids, raise_on_violation=raise_on_violation,
    )
