"""A mission as PX4 is expected to fly it: the whole flight from the ground, on PX4's timing.

`mission_timeline(plan, origin, params)` → `MissionTimeline`: the path (ENU metres from
`origin`) with the time each point is planned (s from the common mission start): on the ground
at home, the NAV_TAKEOFF climb (MPC_TKO_SPEED), the transit to the first waypoint at its
commanded speed (`mission.safety.flight_time_s`'s phases), the stroke on PX4's waypoint timing
with the stroke's parameters (`mission.px4_tuning.px4_waypoint_times_s`: corner stops, waypoint
speed caps, holds), then the end action (NAV_LAND: straight down at MPC_LAND_SPEED; RTL: up to
the return altitude, home, down; hold: stays). `waypoint_times_s` maps each NAV_WAYPOINT's item
seq to its planned time: the schedule the live `ScheduleGuard` holds the swarm to. Separation of
mission flights is verified on these timelines for every timing within a lag
(`mission.lagged_separation`), because PX4 flies the mission on its own clock, not on the
planner's.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from mission.config import SafetyLimits
from mission.mission_paths import (
    acceptance_radius_m,
    waypoint_plan_from_items,
)
from mission.model import GeoPoint
from mission.px4_tuning import px4_waypoint_times_s

NAV_WAYPOINT, NAV_RETURN_TO_LAUNCH, NAV_LAND, NAV_TAKEOFF = 16, 20, 21, 22


@dataclass(frozen=True)
class MissionTimeline:
    """t_s (K,) planned times from the common start; pos_enu_m (K, 3) ENU from the origin;
    waypoint_times_s: NAV_WAYPOINT item seq → planned time of reaching it."""

    t_s: np.ndarray
    pos_enu_m: np.ndarray
    waypoint_times_s: dict[int, float]


def mission_timeline(plan, origin: GeoPoint, params: Mapping[str, float] | None,
                     limits: SafetyLimits | None = None) -> MissionTimeline:
    """See the module doc. `plan`: a `flight.VehiclePlan` (items, home, cruise speed, light);
    `params`: the PX4 parameters the stroke flies with (None: the stroke tuning, {}: defaults)."""
    from mission.geo import geodetic_to_enu
    from mission.safety import flight_time_s

    limits = limits or SafetyLimits()
    home = plan.home or origin
    items = list(plan.items)
    wp = waypoint_plan_from_items(items, origin, home, plan.cruise_speed_m_s, plan.light)
    stroke_t = px4_waypoint_times_s(wp, params, acceptance_radius_m(items))
    phases = flight_time_s(items, home, float(stroke_t[-1]) if len(stroke_t) else 0.0, limits,
                           plan.cruise_speed_m_s)
    home_enu = geodetic_to_enu(np.array([home.lat_deg]), np.array([home.lon_deg]),
                               np.array([home.alt_amsl_m]), origin)[0]
    pts, ts = [], []
    first = wp.pos_enu_m[0]
    if any(it.command == NAV_TAKEOFF for it in items):
        pts += [home_enu, np.array([home_enu[0], home_enu[1], first[2]])]
        ts += [0.0, phases["takeoff"]]
    t0 = phases["takeoff"] + phases["transit"]
    pts += list(wp.pos_enu_m)
    ts += list(t0 + stroke_t)
    t_end = ts[-1]
    last = wp.pos_enu_m[-1]
    if phases["end_action"] == "land":
        pts.append(np.array([last[0], last[1], home_enu[2]]))
        ts.append(t_end + phases["end"])
    elif phases["end_action"] == "rtl":
        up = max(last[2], home_enu[2] + limits.rtl_return_alt_m)
        legs = [np.array([last[0], last[1], up]), np.array([home_enu[0], home_enu[1], up]),
                home_enu]
        share = np.array([abs(up - last[2]), np.linalg.norm(last[:2] - home_enu[:2]),
                          abs(up - home_enu[2])])
        share = share / max(share.sum(), 1e-9)
        for leg, f in zip(legs, np.cumsum(share), strict=True):
            pts.append(leg)
            ts.append(t_end + phases["end"] * float(f))
    seqs = [it.seq for it in items if it.command == NAV_WAYPOINT]
    return MissionTimeline(np.asarray(ts, dtype=float), np.asarray(pts, dtype=float),
                           {s: float(t0 + t) for s, t in zip(seqs, stroke_t, strict=True)})

