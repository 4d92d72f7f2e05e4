"""mission.sync_points (release points cutting lit runs into pieces), mission.sync_epochs (each
epoch proven apart for any timing, the fewest pieces chosen) and how release holds and ordinary
holds enter the waypoint plan and PX4's timeline. Positions are measured back from the items'
own latitude / longitude / altitude with pymap3d, independently of the module's interpolation."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pymap3d
import pytest

from mission.config import LightConfig
from mission.errors import PlanError, SeparationError
from mission.mission_paths import path_from_items, waypoint_plan_from_items
from mission.mission_timeline import mission_timeline
from mission.model import GeoPoint, MissionItem
from mission.sync_epochs import epoch_pieces, lockstep_at, plan_lockstep
from mission.sync_points import RELEASE_HOLD_S, is_release_hold, lit_runs, with_release_points

ORIGIN = GeoPoint(47.397742, 8.545594, 488.0)
NAV_WAYPOINT, NAV_LAND, NAV_TAKEOFF, DO_SET_ACTUATOR, DO_JUMP = 16, 21, 22, 187, 177
LIGHT = LightConfig()
NAN = math.nan


def _geo(e, n, u):
    lat, lon, alt = pymap3d.enu2geodetic(e, n, u, ORIGIN.lat_deg, ORIGIN.lon_deg,
                                         ORIGIN.alt_amsl_m)
    return round(lat * 1e7), round(lon * 1e7), float(alt)


def _mission(points, lit_from: int, lit_to: int, home=None, hold_s=None) -> tuple:
    """Take-off at `home` (ENU), NAV_WAYPOINTs at `points` (ENU), light on after waypoint
    `lit_from` and off after `lit_to`, land below the last point."""
    home = home if home is not None else (points[0][0], points[0][1], 0.0)
    items = []

    def add(**kw):
        items.append(MissionItem(seq=len(items), current=not items, frame=5, **kw))

    x, y, _ = _geo(*home)
    add(command=NAV_TAKEOFF, x=x, y=y, z=ORIGIN.alt_amsl_m + points[0][2])
    for k, p in enumerate(points):
        x, y, z = _geo(*p)
        add(command=NAV_WAYPOINT, param1=(hold_s or {}).get(k, 0.0), param2=0.3, x=x, y=y, z=z)
        if k in (lit_from, lit_to):
            add(command=DO_SET_ACTUATOR, param1=1.0 if k == lit_from else -1.0, param2=NAN,
                param3=NAN, param4=NAN)
    x, y, _ = _geo(*points[-1])
    add(command=NAV_LAND, x=x, y=y, z=ORIGIN.alt_amsl_m)
    lat, lon, alt = pymap3d.enu2geodetic(*home, ORIGIN.lat_deg, ORIGIN.lon_deg, ORIGIN.alt_amsl_m)
    return tuple(items), GeoPoint(float(lat), float(lon), float(alt))


@dataclass(frozen=True)
class Plan:
    """What the lockstep planner reads of a plan (as fly's VehiclePlan)."""

    items: tuple
    home: GeoPoint
    cruise_speed_m_s: float = 1.0
    light: LightConfig = field(default_factory=LightConfig)


def _enu(it: MissionItem) -> np.ndarray:
    return np.array(pymap3d.geodetic2enu(it.x / 1e7, it.y / 1e7, it.z, ORIGIN.lat_deg,
                                         ORIGIN.lon_deg, ORIGIN.alt_amsl_m))


def test_lit_runs_follow_the_light_items():
    items, _ = _mission([(0, 0, 5), (1, 0, 5), (2, 0, 5), (3, 0, 5), (4, 0, 5)], 1, 3)
    assert lit_runs(items, LIGHT) == [(1, 3)]


def test_a_run_is_cut_into_equal_pieces_on_its_path_with_release_holds():
    items, home = _mission([(0, 0, 5), (0, 0, 5.5), (2, 0, 5.5), (2, 3, 5.5)], 1, 2)
    synced = with_release_points(items, path_from_items(items, ORIGIN, home), LIGHT, 4)
    out = synced.items
    assert [it.seq for it in out] == list(range(len(out)))
    assert len(out) == len(items) + 3                       # three points inserted on the run
    rel = [out[s] for s in synced.release_seqs]
    assert all(it.command == NAV_WAYPOINT and it.param1 == RELEASE_HOLD_S for it in rel)
    assert synced.boundary == (True, False, False, False, True)
    xs = [round(float(_enu(it)[0]), 2) for it in rel]
    assert xs == [0.0, 0.5, 1.0, 1.5, 2.0]                  # measured from lat/lon/alt
    assert all(abs(float(_enu(it)[2]) - 5.5) < 0.01 for it in rel)
    # the light still comes on right after the run's first waypoint and goes off after its
    # last; the inserted waypoints fly with the light on
    cmds = [it.command for it in out]
    first = synced.release_seqs[0]
    assert cmds[first + 1] == DO_SET_ACTUATOR and out[first + 1].param1 == 1.0
    assert cmds[synced.release_seqs[-1] + 1] == DO_SET_ACTUATOR
    assert lit_runs(out, LIGHT) == [(1, 5)]
    assert sum(is_release_hold(it) for it in out) == 5
    assert np.allclose(synced.release_enu_m[:, 0], [0, 0.5, 1, 1.5, 2], atol=0.02)


def test_an_existing_waypoint_at_a_piece_end_is_used():
    items, home = _mission([(0, 0, 5), (1, 0, 5), (2, 0, 5)], 0, 2)
    synced = with_release_points(items, path_from_items(items, ORIGIN, home), LIGHT, 2)
    assert len(synced.items) == len(items)
    assert [synced.items[s].command for s in synced.release_seqs] == [NAV_WAYPOINT] * 3


def test_do_jump_missions_are_not_put_in_lockstep():
    items, home = _mission([(0, 0, 5), (1, 0, 5)], 0, 1)
    items = (*items[:-1], MissionItem(seq=len(items) - 1, frame=2, command=DO_JUMP,
                                      param1=1, param2=1), items[-1])
    with pytest.raises(PlanError, match="DO_JUMP"):
        with_release_points(items, path_from_items(items, ORIGIN, home), LIGHT, 2)


def test_release_holds_are_stops_without_planned_time_and_holds_are_waits():
    items, home = _mission([(0, 0, 5), (4, 0, 5), (8, 0, 5)], 0, 2, hold_s={1: 5.0})
    tl = mission_timeline(Plan(items, home), ORIGIN, {})
    arrive, leave = tl.waypoint_rows[items[3].seq]           # the middle waypoint (seq 3)
    assert leave == arrive + 1
    assert tl.t_s[leave] - tl.t_s[arrive] == pytest.approx(5.0)
    assert np.allclose(tl.pos_enu_m[arrive], tl.pos_enu_m[leave])
    synced = with_release_points(items, path_from_items(items, ORIGIN, home), LIGHT, 2)
    wp = waypoint_plan_from_items(synced.items, ORIGIN, home)
    assert wp.hold_s.max() == 0.0 and wp.corner.all()       # 3 release points: stops, no time
    tl2 = mission_timeline(Plan(synced.items, home), ORIGIN, {})
    assert tl2.t_s[-1] < tl.t_s[-1] - 4.0                    # no 3600 s anywhere


def _chase(gap_m: float) -> tuple[dict, dict, dict]:
    """Two vehicles painting 2 m runs along one line at 5 m, B's run starting `gap_m` ahead of
    A's start (A ends where B started when gap = 2)."""
    a = _mission([(0, 0, 5), (2, 0, 5)], 0, 1, home=(0, 0, 0))
    b = _mission([(gap_m, 0, 5), (gap_m + 2, 0, 5)], 0, 1, home=(gap_m, 0, 0))
    plans = {"a": Plan(*a), "b": Plan(*b)}
    return plans, {n: ORIGIN for n in plans}, {"a": 1, "b": 2}


def test_the_fewest_pieces_that_prove_every_epoch_are_chosen():
    """Pieces of 2/m m, released 0.3 m early inside the run (0.05 m at its ends): in epoch k
    A can be at the end of its piece while B is still 0.3 m before the start of its own, so the
    gap is 2.3 - 2/m - 0.3: 1.5 m with 4 pieces, 1.6 m with 5; the proof is conservative by its
    0.05 m sample spacing, so 4 pieces are not proven and 5 are."""
    plans, origins, ids = _chase(2.3)
    bad = lockstep_at(plans, origins, ids, 4, 1.5, (0.3, 0.05))
    assert min(e.min_separation_m for e in bad.epochs) < 1.5
    lp = plan_lockstep(plans, origins, ids, 1.5, (0.3, 0.05))
    assert lp.legs == 5
    assert lp.min_separation_m >= 1.5
    xs = sorted(round(float(_enu(lp.missions["a"].items[s])[0]), 2)
                for s in lp.missions["a"].release_seqs)
    assert xs == [0.0, 0.4, 0.8, 1.2, 1.6, 2.0]


def test_pieces_start_where_a_released_vehicle_may_still_be():
    plans, origins, ids = _chase(2.3)
    lp = plan_lockstep(plans, origins, ids, 1.5, (0.3, 0.05))
    m = lp.missions["a"]
    tl = mission_timeline(Plan(m.items, plans["a"].home), ORIGIN, {})
    radii = [0.05 if b else 0.3 for b in m.boundary]
    pieces = epoch_pieces(tl, m.release_seqs, radii)
    assert len(pieces) == len(m.release_seqs) + 1
    assert pieces[0][0][2] == pytest.approx(0.0, abs=0.01)      # from the ground
    # 0.05 m before the run start back along the path: on the climb below it
    assert pieces[1][0] == pytest.approx([0.0, 0.0, 4.95], abs=0.01)
    assert pieces[2][0][0] == pytest.approx(0.4 - 0.3, abs=0.01)
    assert pieces[2][-1][0] == pytest.approx(0.8, abs=0.01)


def test_runs_too_close_for_any_number_of_pieces_are_refused():
    plans, origins, ids = _chase(1.7)       # 1.7 - 0.3 < 1.5 whatever the pieces
    with pytest.raises(SeparationError, match=r"vehicles 1 and 2 can come .* whatever the "
                                              r"timing between release points"):
        plan_lockstep(plans, origins, ids, 1.5, (0.3, 0.05))
