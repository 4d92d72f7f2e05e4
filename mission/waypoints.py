"""Choosing mission waypoints that PX4 can fly at the planned speed.

Measured on PX4 (DESIGN.md): dense waypoints make PX4 slow down at every one of them (it caps
the speed at each waypoint so that it could stop at the next), spacing below the acceptance
radius stops it at each, while corner waypoints with tuned parameters flew 9/21 cm. So:

- the trajectory is cut into pieces at every pen-up / pen-down change (those points, where the
  light switches and the vehicle is at rest, are always waypoints);
- corners (turns sharper than `corner_angle_deg`, measured over one acceptance radius of path on
  each side) are always waypoints;
- between them, points are added only where the path would otherwise leave the waypoint
  polyline by more than `max_deviation_m`: a breadth-first Ramer–Douglas–Peucker refinement
  in 3-D (the `simplification` package's RDP is 2-D only and silently ignores z), so straight
  runs stay sparse and only curves get denser;
- no two consecutive waypoints are closer than the acceptance radius (the later non-corner one is
  dropped; the deviation this costs is measured and reported, never hidden).

Every leg gets the speed to command: the highest speed the timed trajectory reaches on it.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np

from mission.errors import PlanError
from mission.model import Trajectory
from mission.polyline import segment_distance
from mission.resample import arc_length
from mission.timing import discrete_kinematics


@dataclass(frozen=True)
class WaypointPlan:
    """Waypoints picked from a trajectory.

    index: (K,) sample indices into the trajectory, increasing, first and last included.
    pos_enu_m: (K, 3) waypoint positions, ENU metres.
    leg_speed_m_s: (K−1,) speed to command on the leg from waypoint k to k+1.
    leg_light_on: (K−1,) whether the light is on along leg k.
    corner: (K,) True where the waypoint is a forced one (corner or pen change or end).
    hold_s: (K,) time to hold at each waypoint (param1), from holds in the trajectory.
    max_deviation_m: largest distance of any trajectory sample from the waypoint polyline.
    """

    index: np.ndarray
    pos_enu_m: np.ndarray
    leg_speed_m_s: np.ndarray
    leg_light_on: np.ndarray
    corner: np.ndarray
    hold_s: np.ndarray
    max_deviation_m: float

    def __len__(self) -> int:
        return int(self.index.shape[0])


def _span_of(keep: np.ndarray, n: int) -> np.ndarray:
    """(n,) index j of the span keep[j]..keep[j+1] each sample lies in (keep sorted, 0…n−1)."""
    span = np.repeat(np.arange(len(keep) - 1), np.diff(keep))
    return np.concatenate([span, [len(keep) - 2]])


def polyline_deviation(pos: np.ndarray, keep: np.ndarray,
                       samples: np.ndarray | None = None) -> np.ndarray:
    """Distance of samples to the segment between the kept samples around them.

    `keep` must be sorted and hold the first and last sample index. Returns (N,) for all
    samples, or (M,) for the sorted sample indices `samples`.
    """
    if samples is None:
        j = _span_of(keep, len(pos))
        p = pos
    else:
        j = np.clip(np.searchsorted(keep, samples, side="right") - 1, 0, len(keep) - 2)
        p = pos[samples]
    return segment_distance(p, pos[keep[j]], pos[keep[j + 1]])


def rdp_refine(pos: np.ndarray, forced: np.ndarray, tol_m: float) -> np.ndarray:
    """Sorted indices: `forced` plus the fewest RDP splits keeping every sample within tol_m.

    Breadth-first: each pass splits every offending span at its worst sample, then
    recomputes the deviation of the samples of the split spans only.
    """
    keep = np.unique(np.concatenate([forced, [0, len(pos) - 1]])).astype(np.int64)
    dev = polyline_deviation(pos, keep)
    while True:
        span_max = np.maximum.reduceat(dev, keep[:-1])
        bad_span = span_max > tol_m
        if not bad_span.any():
            return keep
        # the worst sample of each offending span (spans are contiguous runs of samples)
        span = _span_of(keep, len(pos))
        worst = (dev == span_max[span]) & bad_span[span]
        idx = np.flatnonzero(worst)
        _, first = np.unique(span[idx], return_index=True)
        keep = np.unique(np.concatenate([keep, idx[first]]))
        touched = np.flatnonzero(bad_span[span])
        dev[touched] = polyline_deviation(pos, keep, touched)


def corner_indices(pos: np.ndarray, window_m: float, corner_angle_deg: float) -> np.ndarray:
    """Sample indices of corners: local maxima of the turn angle measured over ±window_m."""
    n = len(pos)
    if n < 3:
        return np.zeros(0, dtype=np.int64)
    s = arc_length(pos)
    back = np.clip(np.searchsorted(s, s - window_m, side="right") - 1, 0, n - 1)
    fwd = np.clip(np.searchsorted(s, s + window_m, side="left"), 0, n - 1)
    a = pos - pos[back]
    b = pos[fwd] - pos
    na, nb = np.linalg.norm(a, axis=1), np.linalg.norm(b, axis=1)
    ok = (na > 0) & (nb > 0)
    cos = np.einsum("ij,ij->i", a, b) / np.where(ok, na * nb, 1.0)
    ang = np.where(ok, np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))), 0.0)
    above = ang > corner_angle_deg
    if not above.any():
        return np.zeros(0, dtype=np.int64)
    edges = np.diff(np.concatenate([[0], above.astype(np.int8), [0]]))
    starts = np.flatnonzero(edges == 1)
    run = np.cumsum(edges[:-1] == 1) - 1  # run number of each sample (valid where above)
    run_max = np.maximum.reduceat(np.where(above, ang, -1.0), starts)
    hit = np.flatnonzero(above & (ang == run_max[np.clip(run, 0, None)]))
    _, first = np.unique(run[hit], return_index=True)
    return hit[first].astype(np.int64)


def _enforce_min_spacing(pos: np.ndarray, keep: np.ndarray, forced: set[int],
                         min_m: float) -> np.ndarray:
    """Drop non-forced waypoints closer than `min_m` to the previous one (forced ones stay)."""
    idx = keep.tolist()
    pts = dict(zip(idx, pos[keep].tolist(), strict=True))
    out: list[int] = [idx[0]]
    for k in idx[1:]:
        if math.dist(pts[k], pts[out[-1]]) >= min_m:
            out.append(k)
        elif k in forced:
            if out[-1] in forced:
                out.append(k)
            else:
                out[-1] = k
    return np.array(out, dtype=np.int64)


def choose_waypoints(traj: Trajectory, acceptance_radius_m: float = 0.3,
                     max_deviation_m: float = 0.05, corner_angle_deg: float = 30.0
                     ) -> WaypointPlan:
    """Pick waypoints from `traj` (see module doc). Pure; the trajectory is not modified."""
    pos = traj.pos_enu_m
    n = len(pos)
    if n < 2:
        raise PlanError(f"a trajectory needs at least 2 samples for waypoints, got {n}")
    light = traj.light_on
    # pen changes: the sample where the lit/unlit state of the arriving segment changes
    change = np.flatnonzero(light[1:-1] != light[2:]) + 1 if n > 2 else np.zeros(0, np.int64)
    # holds (repeated positions) also end a piece
    still = np.flatnonzero(np.linalg.norm(np.diff(pos, axis=0), axis=1) == 0)
    ends = np.unique(np.concatenate([[0, n - 1], change, still, still + 1])).astype(np.int64)
    forced = [ends]
    pieces = list(itertools.pairwise(ends.tolist()))
    keep_all: list[np.ndarray] = []
    for a, b in pieces:
        if b - a < 1:
            continue
        sub = pos[a:b + 1]
        if b - a >= 2 and np.linalg.norm(np.diff(sub, axis=0), axis=1).min() > 0:
            c = corner_indices(sub, acceptance_radius_m, corner_angle_deg)
            forced.append(c + a)
            k = rdp_refine(sub, c, max_deviation_m) + a
        else:
            k = np.array([a, b])
        keep_all.append(k)
    forced_idx = np.unique(np.concatenate(forced)).astype(np.int64)
    keep = np.unique(np.concatenate([*keep_all, ends]))
    keep = _enforce_min_spacing(pos, keep, set(forced_idx.tolist()) | set(ends.tolist()),
                                acceptance_radius_m)
    # pen-change points must survive even if close to each other
    keep = np.unique(np.concatenate([keep, ends]))
    dev = float(polyline_deviation(pos, keep).max()) if len(keep) >= 2 else 0.0
    # a hold (same position, later time) becomes param1 of one waypoint
    same = np.concatenate([[False], np.all(pos[keep[1:]] == pos[keep[:-1]], axis=1)])
    hold = np.zeros(len(keep))
    for j in np.flatnonzero(same):
        hold[j] = traj.t_s[keep[j]] - traj.t_s[keep[j - 1]]
    grp = np.cumsum(~same) - 1
    hold_s = np.bincount(grp, weights=hold)
    first_of = np.flatnonzero(~same)
    last_of = np.concatenate([first_of[1:] - 1, [len(keep) - 1]])
    u, _ = discrete_kinematics(traj.t_s, pos)
    seg_speed = np.linalg.norm(u, axis=1)
    a_idx, b_idx = keep[last_of[:-1]], keep[first_of[1:]]
    # legs are contiguous sample runs from a_idx[k]; holds between them have zero speed
    leg_speed = np.maximum.reduceat(seg_speed, a_idx) if len(a_idx) else np.zeros(0)
    leg_light = light[b_idx]
    kept = keep[first_of]
    return WaypointPlan(index=kept, pos_enu_m=pos[kept].copy(), leg_speed_m_s=leg_speed,
                        leg_light_on=np.asarray(leg_light, dtype=bool),
                        corner=np.isin(kept, forced_idx) | np.isin(keep[last_of], forced_idx),
                        hold_s=hold_s, max_deviation_m=dev)
