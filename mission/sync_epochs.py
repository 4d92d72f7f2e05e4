"""Missions in lockstep, proven apart for any timing: the pieces between release points.

With release points (`mission.sync_points`) a swarm flies in *epochs*: the ground station
releases every vehicle from its release point k at once, only after every vehicle has come within
`release_radius_m` of it, and PX4 stops at release point k+1 by itself. So during epoch k+1
each vehicle is somewhere on its own piece of path — from `release_radius_m` before release
point k (where it may still have been when released) to release point k+1 (where it waits) — and
every other vehicle is on its own piece of the same epoch, whatever the timing inside. An epoch
is therefore safe when the pieces are at least the minimum separation apart as swept paths
(`mission.lagged_separation` with an infinite lag, conservative by its sample spacing): no
timing model, no lag, no reaction time enters the proof. Epoch 0 runs from the ground (the
take-off and transit of `mission.mission_timeline`) to the first release point, the last from
the last release point to the landing.

`plan_lockstep` cuts every lit run into the fewest equal pieces (`legs`) for which every epoch is
proven, and raises SeparationError when none is: pieces no shorter than `MIN_PIECE_M`, at most
`MAX_LEGS`, and the same number of lit runs on every vehicle. Pure functions.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, replace

import numpy as np

from mission.errors import PlanError, SeparationError
from mission.lagged_separation import check_lagged_separation
from mission.mission_paths import path_from_items
from mission.mission_timeline import MissionTimeline, mission_timeline
from mission.model import GeoPoint
from mission.sync_points import SyncedMission, lit_runs, with_release_points

#: a lit piece is never cut shorter than this (its ends are PX4 waypoints)
MIN_PIECE_M = 0.1
MAX_LEGS = 30
#: distances up to this far above the limit are reported exactly (beyond: inf, "clear")
REPORT_BEYOND_M = 1.0


@dataclass(frozen=True)
class Epoch:
    """One epoch's proof: `index` (0 = from the ground), `what` it is, the smallest distance of
    two vehicles' pieces (conservative; inf when none came within `REPORT_BEYOND_M` of the
    limit), the pair (plan vehicle ids), and whether it is a piece of a lit run."""

    index: int
    what: str
    min_separation_m: float
    worst_pair: tuple[int, int] | None
    lit: bool = False


@dataclass(frozen=True)
class LockstepPlan:
    """`legs` pieces per lit run; each vehicle's `SyncedMission` (by name); every epoch's
    proof; the release radius the ground station must keep at each release point (in flight
    order, the same for every vehicle)."""

    legs: int
    missions: dict[str, SyncedMission]
    epochs: tuple[Epoch, ...]
    release_radii_m: tuple[float, ...]

    @property
    def min_separation_m(self) -> float:
        return min((e.min_separation_m for e in self.epochs), default=math.inf)

    def to_json(self) -> dict:
        worst = min(self.epochs, key=lambda e: e.min_separation_m, default=None)
        return {"legs_per_lit_run": self.legs,
                "release_radius_m": sorted(set(self.release_radii_m)),
                "release_points": {n: len(m.release_seqs) for n, m in self.missions.items()},
                "epochs": len(self.epochs),
                "min_separation_m": None if worst is None or math.isinf(worst.min_separation_m)
                else round(worst.min_separation_m, 3),
                "worst_epoch": None if worst is None else worst.what,
                "worst_pair": list(worst.worst_pair) if worst and worst.worst_pair else None}


def epoch_pieces(tl: MissionTimeline, release_seqs, radii_m) -> list[np.ndarray]:
    """The (len(release_seqs) + 1) pieces of path a vehicle can be on in each epoch (ENU, the
    timeline's frame): from the ground to the first release point, then from `radii_m[k]`
    before release point k (back along the path: where it may still be when released) to the
    next one, the last to the end."""
    pos = tl.pos_enu_m
    cuts = [tl.waypoint_rows[s][0] for s in release_seqs]
    pieces, start = [], 0
    for k, row in enumerate([*cuts, len(pos) - 1]):
        piece = pos[start:row + 1]
        if k > 0:
            piece = np.vstack([_back_along(pos, start, radii_m[k - 1]), piece])
        pieces.append(piece)
        start = row
    return pieces


def _back_along(pos: np.ndarray, row: int, dist_m: float) -> np.ndarray:
    """The point `dist_m` back along the polyline `pos` from vertex `row`."""
    left = dist_m
    for i in range(row, 0, -1):
        d = float(np.linalg.norm(pos[i] - pos[i - 1]))
        if d >= left and d > 0:
            return pos[i] + (pos[i - 1] - pos[i]) * (left / d)
        left -= d
    return pos[0]


def check_epochs(pieces: Mapping[int, list[np.ndarray]], min_separation_m: float,
                 spacing_m: float = 0.05, names: list[str] | None = None,
                 lit: list[bool] | None = None) -> list[Epoch]:
    """Each epoch's swept-path proof over every vehicle's piece of it (`pieces`: vehicle id →
    its pieces, one per epoch, all in one frame); `names`/`lit` say what each epoch is."""
    ids = list(pieces)
    n = {len(p) for p in pieces.values()}
    if len(n) != 1:
        raise PlanError(f"lockstep: the vehicles have different numbers of epochs ({sorted(n)})")
    out = []
    for k in range(n.pop()):
        paths = [(np.arange(len(pieces[v][k]), dtype=float), pieces[v][k]) for v in ids]
        rep = check_lagged_separation(paths, min_separation_m + REPORT_BEYOND_M, math.inf,
                                      vehicle_ids=ids, spacing_m=spacing_m,
                                      raise_on_violation=False)
        what = names[k] if names is not None else f"epoch {k}"
        out.append(Epoch(k, what, rep.min_separation_m, rep.worst_pair,
                         bool(lit[k]) if lit is not None else False))
    return out


def epoch_names(runs: int, legs: int) -> list[tuple[str, bool]]:
    """(what, lit) of each epoch of `runs` lit runs in `legs` pieces, in flight order."""
    out = [("take-off and transit to the first lit run", False)]
    for r in range(1, runs + 1):
        out += [(f"lit run {r}, piece {q} of {legs}", True) for q in range(1, legs + 1)]
        out.append((f"transit to lit run {r + 1}" if r < runs else "exit and landing", False))
    return out


def lockstep_at(plans: Mapping[str, object], origins: Mapping[str, GeoPoint],
                ids: Mapping[str, int], legs: int, min_separation_m: float,
                radii: tuple[float, float], spacing_m: float = 0.05) -> LockstepPlan:
    """The missions with release points cutting each lit run into `legs` pieces, and every
    epoch's proof (not raised). `plans`: name → a plan with items, home, cruise_speed_m_s and
    light (`gcs_plugin.swarm.fly_options.VehiclePlan`); `origins`: name → its ENU origin;
    `radii`: the release radius inside a lit run and at its first and last waypoint."""
    from mission.geo import enu_to_geodetic, geodetic_to_enu

    names = list(plans)
    ref = origins[names[0]]
    missions, pieces, runs, shapes = {}, {}, set(), set()
    for n in names:
        p, o = plans[n], origins[n]
        synced = with_release_points(p.items, path_from_items(list(p.items), o, p.home or o),
                                     p.light, legs)
        tl = mission_timeline(replace(p, items=synced.items), o, {})
        lat, lon, alt = enu_to_geodetic(tl.pos_enu_m, o)
        tl = replace(tl, pos_enu_m=geodetic_to_enu(lat, lon, alt, ref))
        missions[n], runs, shapes = synced, runs | {synced.runs}, shapes | {synced.boundary}
        radii_m = tuple(radii[1] if b else radii[0] for b in synced.boundary)
        pieces[ids[n]] = epoch_pieces(tl, synced.release_seqs, radii_m)
    if len(runs) != 1 or len(shapes) != 1:
        raise SeparationError(f"the vehicles paint different numbers of lit runs "
                              f"({sorted(runs)}): they cannot fly in lockstep")
    what = epoch_names(runs.pop(), legs)
    epochs = check_epochs(pieces, min_separation_m, spacing_m, [w for w, _ in what],
                          [lit for _, lit in what])
    return LockstepPlan(legs, missions, tuple(epochs), radii_m)


def plan_lockstep(plans: Mapping[str, object], origins: Mapping[str, GeoPoint],
                  ids: Mapping[str, int], min_separation_m: float,
                  radii: tuple[float, float], spacing_m: float = 0.05) -> LockstepPlan:
    """The fewest pieces per lit run for which every epoch is proven (module doc). Raises
    SeparationError naming the epoch and the pair that no number of pieces can keep apart."""
    names = list(plans)
    if not names:
        raise PlanError("lockstep: no vehicles")
    lengths = [_lit_lengths(plans[n], origins[n]) for n in names]
    shortest = min((x for ls in lengths for x in ls), default=0.0)
    most = max(1, min(MAX_LEGS, int(shortest // MIN_PIECE_M)))
    for legs in range(1, most + 1):
        plan = lockstep_at(plans, origins, ids, legs, min_separation_m, radii, spacing_m)
        bad = [e for e in plan.epochs if e.min_separation_m < min_separation_m]
        if not bad:
            return plan
        if not all(e.lit for e in bad):
            bad = [e for e in bad if not e.lit]   # a transit, the take-off or the landing:
            break                                 # no cut of the lit runs helps
    worst, best = min(bad, key=lambda e: e.min_separation_m), plan
    a, b = worst.worst_pair
    how = (f"with {best.legs} piece(s) per lit run (release radius {radii[0]:g} m, "
           f"{radii[1]:g} m where the light switches)" if worst.lit
           else "(no cut of the lit runs helps there)")
    raise SeparationError(
        f"vehicles {a} and {b} can come {worst.min_separation_m:.2f} m apart (limit "
        f"{min_separation_m:g} m) in {worst.what} in lockstep {how}, whatever the timing "
        f"between release points")


def _lit_lengths(plan, origin: GeoPoint) -> list[float]:
    """The path length of each lit run of a plan (m)."""
    path = path_from_items(list(plan.items), origin, plan.home or origin)
    out = []
    for a, b in lit_runs(plan.items, plan.light):
        out.append(float(np.linalg.norm(np.diff(path[a:b + 1], axis=0), axis=1).sum()))
    return out
