"""Where a swarm's missions wait for each other: the release points of a mission in lockstep.

PX4 flies every mission on its own clock, so two vehicles painting shares of one drawing that
meet end to end drift apart in time by more than any timing model can promise. A show in
lockstep instead cuts each lit run into `legs` pieces of equal length and makes every piece's
end a *release point*: a NAV_WAYPOINT whose hold (param1) is `RELEASE_HOLD_S`, so PX4 stops
there and waits; the ground station releases the whole swarm together (MISSION_SET_CURRENT to
the next item, `gcs_plugin.swarm.sync_release`) once every vehicle has come within the release
radius of its own release point. Between two releases every vehicle moves only along its piece,
whatever its timing: `mission.sync_epochs` proves the pieces apart for any timing.

Release points: the first waypoint of each lit run (the light comes on after it, when released),
`legs - 1` points inside the run at equal arc length (an existing waypoint within `SNAP_M` is
used, else a NAV_WAYPOINT is inserted on the leg, after the leg's DO items), and the last
waypoint of the run (the light goes off after it, when released). `is_release_hold` tells the
release holds apart from ordinary holds; their wait is no planned time (the ground station ends
it). Pure functions.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from mission.config import LightConfig
from mission.errors import PlanError
from mission.items import light_of_item
from mission.model import GeoPoint, MissionItem

NAV_WAYPOINT, DO_JUMP = 16, 177
#: the hold of a release point: long enough that PX4 never leaves it on its own while the
#: ground station flies the swarm (one that cannot release it leaves it to the vehicle's
#: data-link-loss failsafe, NAV_DLL_ACT, after COM_DL_LOSS_T)
RELEASE_HOLD_S = 3600.0
#: an existing waypoint this close to a piece's end (along the run) is used as its release point
SNAP_M = 0.02


def is_release_hold(item: MissionItem) -> bool:
    """A NAV_WAYPOINT that waits for the ground station's release (param1 >= RELEASE_HOLD_S)."""
    return item.command == NAV_WAYPOINT and float(item.param1) >= RELEASE_HOLD_S


@dataclass(frozen=True)
class SyncedMission:
    """A mission with its release points: `items` (renumbered), `release_seqs` the item seqs of
    the release waypoints in flight order, `release_enu_m` (R, 3) their positions (ENU metres
    from the origin the path was given in), `boundary` (R,) whether each is a lit run's first or
    last waypoint (the light switches when it is released), `runs` the number of lit runs."""

    items: tuple[MissionItem, ...]
    release_seqs: tuple[int, ...]
    release_enu_m: np.ndarray
    boundary: tuple[bool, ...]
    runs: int


def lit_runs(items: Sequence[MissionItem], light: LightConfig) -> list[tuple[int, int]]:
    """(first, last) waypoint numbers (0-based among the NAV_WAYPOINTs) of each lit run."""
    lit, on, n_wp = [], False, 0
    for it in items:
        state = light_of_item(it, light)
        if state is not None:
            on = state
        elif it.command == NAV_WAYPOINT:
            if n_wp > 0:
                lit.append(on)       # the leg that ends at this waypoint
            n_wp += 1
    runs, start = [], None
    for k, leg_on in enumerate([*lit, False]):
        if leg_on and start is None:
            start = k
        elif not leg_on and start is not None:
            runs.append((start, k))
            start = None
    return runs


def with_release_points(items: Sequence[MissionItem], path_enu_m: np.ndarray,
                        light: LightConfig, legs: int) -> SyncedMission:
    """The mission with release points cutting each lit run into `legs` equal pieces (see the
    module doc). `path_enu_m`: the NAV_WAYPOINTs' positions (`mission_paths.path_from_items`)."""
    if legs < 1:
        raise PlanError(f"release points: legs must be >= 1, not {legs}")
    if any(it.command == DO_JUMP for it in items):
        raise PlanError("release points: a mission with DO_JUMP cannot be put in lockstep")
    path = np.asarray(path_enu_m, dtype=float).reshape(-1, 3)
    wp_items = [i for i, it in enumerate(items) if it.command == NAV_WAYPOINT]
    if len(wp_items) != len(path):
        raise PlanError(f"release points: {len(path)} positions for {len(wp_items)} waypoints")
    runs = lit_runs(items, light)
    inserts: dict[int, list[tuple[float, MissionItem, np.ndarray]]] = {}
    release: list[tuple] = []   # ("wp", waypoint number | "new", leg, s, boundary)
    for a, b in runs:
        ends = [("wp", a, 0.0, None), *_piece_ends(items, wp_items, path, a, b, legs),
                ("wp", b, 0.0, None)]
        for i, (kind, k, s, new) in enumerate(ends):
            if release and release[-1][:3] == (kind, k, s):
                continue    # two piece ends on one waypoint: one release point
            if kind == "new":
                inserts.setdefault(k, []).append((s, new[0], new[1]))
            release.append((kind, k, s, i in (0, len(ends) - 1)))
    return _assemble(items, wp_items, path, inserts, release, len(runs))


def _piece_ends(items, wp_items, path, a: int, b: int, legs: int):
    """The `legs - 1` inner piece ends of the run from waypoint a to b: ("wp", k, 0, None) for
    an existing waypoint k, ("new", k, s, (item, pos)) for a point on the leg k -> k+1."""
    seg = np.linalg.norm(np.diff(path[a:b + 1], axis=0), axis=1)
    along = np.concatenate([[0.0], np.cumsum(seg)])
    out = []
    for q in range(1, legs):
        s = along[-1] * q / legs
        j = int(np.clip(np.searchsorted(along, s, side="right") - 1, 0, len(seg) - 1))
        if abs(along[j] - s) <= SNAP_M or abs(along[j + 1] - s) <= SNAP_M:
            k = a + j if abs(along[j] - s) <= abs(along[j + 1] - s) else a + j + 1
            out.append(("wp", k, 0.0, None))
            continue
        f = (s - along[j]) / max(seg[j], 1e-12)
        lo, hi = items[wp_items[a + j]], items[wp_items[a + j + 1]]
        out.append(("new", a + j, float(s), (_between(lo, hi, f),
                                            path[a + j] + f * (path[a + j + 1] - path[a + j]))))
    return out


def _between(lo: MissionItem, hi: MissionItem, f: float) -> MissionItem:
    """A NAV_WAYPOINT at fraction f of the way from `lo` to `hi` (same frame; `hi`'s
    acceptance radius and yaw)."""
    if lo.frame != hi.frame:
        raise PlanError(f"release points: items {lo.seq} and {hi.seq} are in different frames")
    return replace(hi, x=round(lo.x + f * (hi.x - lo.x)), y=round(lo.y + f * (hi.y - lo.y)),
                   z=float(lo.z + f * (hi.z - lo.z)), current=False)


def _assemble(items, wp_items, path, inserts, release, runs: int) -> SyncedMission:
    """Items with the inserted waypoints (each just before the waypoint that ends its leg, after
    the leg's DO items), renumbered, and the release holds set."""
    before = {wp_items[k + 1]: sorted(v, key=lambda e: e[0]) for k, v in inserts.items()}
    out: list[MissionItem] = []
    wp_seq: dict[int, int] = {}
    new_seq: dict[tuple[int, float], tuple[int, np.ndarray]] = {}
    for i, it in enumerate(items):
        for s, new, pos in before.get(i, []):
            k = next(k for k, w in enumerate(wp_items) if w == i) - 1
            new_seq[(k, s)] = (len(out), pos)
            out.append(replace(new, seq=len(out)))
        if it.command == NAV_WAYPOINT:
            wp_seq[wp_items.index(i)] = len(out)
        out.append(replace(it, seq=len(out), current=len(out) == 0))
    seqs, pos, boundary = [], [], []
    for kind, k, s, edge in release:
        seq, p = (wp_seq[k], path[k]) if kind == "wp" else new_seq[(k, s)]
        seqs.append(seq)
        pos.append(p)
        boundary.append(edge)
        out[seq] = replace(out[seq], param1=RELEASE_HOLD_S)
    return SyncedMission(tuple(out), tuple(seqs), np.asarray(pos, dtype=float).reshape(-1, 3),
                         tuple(boundary), runs)


def release_points_geodetic(synced: SyncedMission, origin: GeoPoint
                            ) -> list[tuple[float, float, float]]:
    """Each release point as (lat, lon, alt AMSL) from its ENU position about `origin`."""
    from mission.geo import enu_to_geodetic

    if not len(synced.release_enu_m):
        return []
    lat, lon, alt = enu_to_geodetic(synced.release_enu_m, origin)
    return [(float(a), float(b), float(c)) for a, b, c in zip(
        np.atleast_1d(lat), np.atleast_1d(lon), np.atleast_1d(alt), strict=True)]
