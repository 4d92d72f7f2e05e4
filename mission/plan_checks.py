"""Safety checks of a mission read back from a file (`dronepaint fly` on a `.plan`), before any
link is opened.

`dronepaint plan` checks the timed trajectory it built (`mission.safety.check_mission`); a `.plan`
file on disk may have been edited, truncated or written by another tool, and only its items and
home are left. `check_plan_items` runs the checks that still apply to items, with the same
`SafetyError` (check name, vehicle, item, value, limit) and the same wording as `check_mission`,
item numbers in place of trajectory times:

- home: finite, latitude/longitude on the globe, altitude AMSL in [-450, 9000] m (the Dead Sea
  shore to the highest airfields: anything else is a corrupt file, e.g. -500 m);
- item_count: 1 ≤ items ≤ `limits.max_items` (PX4's 10000), sequence numbers 0, 1, 2, …;
- finite numbers: altitude and coordinates of every item; parameters finite except where PX4
  reads NaN as "leave unchanged" (a NAV item's yaw, param4; DO_SET_ACTUATOR's outputs);
- px4_command / px4_frame: commands PX4's mission protocol runs and frames it takes
  (`PX4_MISSION_COMMANDS`, after PX4's `mavlink_mission.cpp`; DO_SET_SERVO is accepted here for
  the autopilots `dronepaint plan --light-command servo` targets);
- min_altitude: every waypoint, take-off and loiter at least `limits.min_alt_rel_home_m` above
  home (a landing's altitude is where the ground is: only the AMSL range applies);
- distance_from_home: horizontal distance ≤ `limits.max_distance_from_home_m`;
- speed: DO_CHANGE_SPEED speeds ≤ `limits.max_speed_m_s` (-1 / 0 = no change), the cruise
  speed finite and > 0;
- geofence: every positional item inside the file's inclusion polygon.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from mission.config import SafetyLimits
from mission.errors import SafetyError
from mission.geo import geodetic_to_enu
from mission.model import GeoPoint, MissionItem
from mission.safety import points_in_polygon

NAV_WAYPOINT, NAV_LOITER_UNLIM, NAV_LOITER_TURNS, NAV_LOITER_TIME = 16, 17, 18, 19
NAV_RETURN_TO_LAUNCH, NAV_LAND, NAV_TAKEOFF, NAV_LOITER_TO_ALT = 20, 21, 22, 31
DO_CHANGE_SPEED, DO_SET_SERVO, DO_SET_ACTUATOR = 178, 183, 187

#: Commands PX4's mission protocol stores and runs (PX4 `mavlink_mission.cpp`); others are
#: answered MAV_MISSION_UNSUPPORTED.
PX4_MISSION_COMMANDS = frozenset({
    16, 17, 18, 19, 20, 21, 22, 31, 84, 85, 93,            # NAV_*
    112, 115,                                              # CONDITION_DELAY, CONDITION_YAW
    177, 178, 179, DO_SET_SERVO, 187, 189,                 # DO_JUMP, _CHANGE_SPEED, _SET_HOME, ...
    195, 197, 201, 203, 205, 206, 214, 1000, 2000, 2001, 3000,
})
POSITIONAL = frozenset({NAV_WAYPOINT, NAV_LOITER_UNLIM, NAV_LOITER_TURNS, NAV_LOITER_TIME,
                        NAV_LAND, NAV_TAKEOFF, NAV_LOITER_TO_ALT})
_ABOVE_HOME = POSITIONAL - {NAV_LAND}
FRAME_GLOBAL_INT, FRAME_MISSION, FRAME_GLOBAL_RELATIVE_ALT_INT = 5, 2, 6
_GLOBAL_FRAMES = (0, 3, FRAME_GLOBAL_INT, FRAME_GLOBAL_RELATIVE_ALT_INT)
AMSL_RANGE_M = (-450.0, 9000.0)


def _fail(check: str, vid: int, msg: str, item: int | None = None, value=None, limit=None):
    raise SafetyError(f"vehicle {vid}: {msg}", check=check, vehicle_id=vid, item=item,
                      value=value, limit=limit)


def check_home(home: GeoPoint | None, vid: int) -> None:
    """The planned home: finite, on the globe, a plausible AMSL altitude."""
    if home is None:
        _fail("home", vid, "the plan has no planned home position")
    lat, lon, alt = home.lat_deg, home.lon_deg, home.alt_amsl_m
    if not all(math.isfinite(v) for v in (lat, lon, alt)):
        _fail("home", vid, f"home position ({lat}, {lon}, {alt}) is not finite")
    if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
        _fail("home", vid, f"home position ({lat}, {lon}) is not on the globe")
    if not AMSL_RANGE_M[0] <= alt <= AMSL_RANGE_M[1]:
        _fail("home", vid, f"home altitude {alt:g} m AMSL is outside {AMSL_RANGE_M[0]:g}.."
                           f"{AMSL_RANGE_M[1]:g} m", value=alt)


def _nan_allowed(it: MissionItem, k: int) -> bool:
    """PX4 reads NaN as "unchanged": a NAV item's yaw (param4), DO_SET_ACTUATOR's outputs."""
    return (it.command == DO_SET_ACTUATOR) or (k == 4 and it.command in POSITIONAL)


def check_item_numbers(items: Sequence[MissionItem], vid: int) -> None:
    """Sequence, commands, frames and finite numbers of every item."""
    for i, it in enumerate(items):
        if it.seq != i:
            _fail("sequence", vid, f"item {i} has sequence number {it.seq}", item=i)
        if it.command not in PX4_MISSION_COMMANDS:
            _fail("px4_command", vid, f"item {i}: command {it.command} is not one PX4 runs in a "
                                      f"mission (it would be refused: MAV_MISSION_UNSUPPORTED)",
                  item=i, value=it.command)
        if it.command in POSITIONAL and it.frame not in _GLOBAL_FRAMES:
            _fail("px4_frame", vid, f"item {i}: frame {it.frame} is not a global frame PX4 "
                                    f"takes for command {it.command}", item=i, value=it.frame)
        for k, v in enumerate((it.param1, it.param2, it.param3, it.param4), start=1):
            v = float(v)
            if math.isinf(v) or (math.isnan(v) and not _nan_allowed(it, k)):
                _fail("finite", vid, f"item {i}: param{k} is {v} (command {it.command})",
                      item=i, value=v)
        if not math.isfinite(float(it.z)):
            _fail("finite", vid, f"item {i}: altitude is {float(it.z)} (command {it.command})",
                  item=i, value=float(it.z))


def _positions(items: Sequence[MissionItem], home: GeoPoint, vid: int):
    """(indices, AMSL altitudes, ENU from home) of the positional items."""
    idx, lat, lon, alt = [], [], [], []
    for i, it in enumerate(items):
        if it.command not in POSITIONAL:
            continue
        here = it.x == 0 and it.y == 0 and it.command in (NAV_TAKEOFF, NAV_LAND)
        la, lo = (home.lat_deg, home.lon_deg) if here else (it.x / 1e7, it.y / 1e7)
        if not (-90.0 <= la <= 90.0 and -180.0 <= lo <= 180.0):
            _fail("coordinates", vid, f"item {i}: ({la}, {lo}) is not on the globe", item=i)
        a = float(it.z) + (home.alt_amsl_m if it.frame in (3, FRAME_GLOBAL_RELATIVE_ALT_INT)
                           else 0.0)
        if not AMSL_RANGE_M[0] <= a <= AMSL_RANGE_M[1]:
            _fail("min_altitude" if a < AMSL_RANGE_M[0] else "max_altitude", vid,
                  f"item {i}: altitude {a:g} m AMSL is outside {AMSL_RANGE_M[0]:g}.."
                  f"{AMSL_RANGE_M[1]:g} m", item=i, value=a)
        idx.append(i)
        lat.append(la)
        lon.append(lo)
        alt.append(a)
    if not idx:
        return [], np.empty(0), np.empty((0, 3))
    enu = np.atleast_2d(geodetic_to_enu(np.array(lat), np.array(lon), np.array(alt), home))
    return idx, np.array(alt), enu


def check_plan_items(items: Sequence[MissionItem], home: GeoPoint | None, limits: SafetyLimits,
                     vehicle_id: int, cruise_speed_m_s: float = 1.0,
                     fence_polygon_latlon_deg: Sequence[tuple[float, float]] | None = None
                     ) -> dict:
    """Every check of the module docstring on one vehicle's items; SafetyError at the first
    violation, else {check: {"ok", "value", "limit"}}."""
    vid = vehicle_id
    check_home(home, vid)
    n = len(items)
    if n == 0:
        _fail("item_count", vid, "the plan has no mission items", value=0)
    if n > limits.max_items:
        _fail("item_count", vid, f"{n} mission items exceed the limit of {limits.max_items}",
              value=n, limit=limits.max_items)
    out: dict = {"item_count": {"ok": True, "value": n, "limit": limits.max_items}}
    check_item_numbers(items, vid)
    if not (math.isfinite(cruise_speed_m_s) and 0 < cruise_speed_m_s <= limits.max_speed_m_s):
        _fail("speed", vid, f"cruise speed {cruise_speed_m_s} m/s is not in (0, "
                            f"{limits.max_speed_m_s:g}] m/s", value=cruise_speed_m_s,
              limit=limits.max_speed_m_s)
    speeds = [(i, float(it.param2)) for i, it in enumerate(items) if it.command == DO_CHANGE_SPEED]
    for i, s in speeds:
        if s > limits.max_speed_m_s * (1 + 1e-6):
            _fail("speed", vid, f"speed {s:.3f} m/s at item {i} exceeds the limit "
                                f"{limits.max_speed_m_s:g} m/s", item=i, value=s,
                  limit=limits.max_speed_m_s)
        if s < 0 and s != -1.0:
            _fail("speed", vid, f"speed {s:g} m/s at item {i} is negative (-1: no change)",
                  item=i, value=s)
    out["speed"] = {"ok": True, "value": max([s for _, s in speeds] + [cruise_speed_m_s]),
                    "limit": limits.max_speed_m_s}
    idx, _, enu = _positions(items, home, vid)
    _check_geometry(items, idx, enu, limits, vid, out)
    if fence_polygon_latlon_deg:
        _check_fence(idx, enu, home, fence_polygon_latlon_deg, vid, out)
    return out


def _check_geometry(items, idx, enu, limits: SafetyLimits, vid: int, out: dict) -> None:
    above = [k for k, i in enumerate(idx) if items[i].command in _ABOVE_HOME]
    if not above:
        _fail("min_altitude", vid, "the plan has no waypoint above home")
    up = enu[above, 2]
    low = np.flatnonzero(up < limits.min_alt_rel_home_m - 1e-9)
    if low.size:
        k = above[int(low[0])]
        _fail("min_altitude", vid, f"altitude {enu[k, 2]:.2f} m above home at item {idx[k]} "
                                   f"is below the minimum {limits.min_alt_rel_home_m:g} m",
              item=idx[k], value=float(enu[k, 2]), limit=limits.min_alt_rel_home_m)
    out["min_altitude"] = {"ok": True, "value": float(up.min()),
                           "limit": limits.min_alt_rel_home_m}
    dist = np.linalg.norm(enu[:, :2], axis=1)
    far = np.flatnonzero(dist > limits.max_distance_from_home_m * (1 + 1e-6))
    if far.size:
        k = int(far[0])
        _fail("distance_from_home", vid, f"horizontal distance from home {dist[k]:.3f} m at "
                                         f"item {idx[k]} exceeds the limit "
                                         f"{limits.max_distance_from_home_m:g} m",
              item=idx[k], value=float(dist[k]), limit=limits.max_distance_from_home_m)
    out["distance_from_home"] = {"ok": True, "value": float(dist.max()),
                                 "limit": limits.max_distance_from_home_m}


def _check_fence(idx, enu, home: GeoPoint, polygon, vid: int, out: dict) -> None:
    poly = np.array([(float(a), float(b)) for a, b in polygon], dtype=float)
    if len(poly) < 3 or not np.all(np.isfinite(poly)):
        _fail("geofence", vid, "the geofence polygon needs 3+ finite vertices")
    fence_enu = np.atleast_2d(geodetic_to_enu(poly[:, 0], poly[:, 1],
                                              np.full(len(poly), home.alt_amsl_m), home))
    inside = points_in_polygon(enu[:, :2], fence_enu[:, :2])
    if not inside.all():
        k = int(np.flatnonzero(~inside)[0])
        _fail("geofence", vid, f"item {idx[k]} at ({enu[k, 0]:.1f}, {enu[k, 1]:.1f}) m from "
                               f"home is outside the geofence", item=idx[k])
    out["geofence"] = {"ok": True, "value": len(idx), "limit": None}
