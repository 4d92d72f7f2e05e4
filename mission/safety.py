"""Safety checks a plan must pass before anything is written or sent.

Each check raises SafetyError(check=…, vehicle_id, item or t_s, value, limit) at the first
violation and returns a summary entry when it passes. Checked on the timed trajectory (every
sample, the kinematics of `mission.timing.discrete_kinematics`) and on the mission items:

- geofence: every sample and waypoint inside the inclusion polygon (ENU point-in-polygon after
  projecting the fence through pymap3d) and within its altitude band (relative to home);
- altitude: never below `limits.min_alt_rel_home_m` along the trajectory;
- speed and acceleration limits;
- item count ≤ `limits.max_items` (PX4 accepts 10000);
- horizontal distance from home ≤ `limits.max_distance_from_home_m`;
- battery: the whole flight (`flight_time_s`: take-off climb, transit to the first waypoint,
  painting, landing or RTL) ≤ `limits.endurance_s * (charge - limits.battery_reserve_frac)`
  (`check_battery`; charge 1.0 at plan time, the vehicle's reported charge at fly time).
  The live loop checks the same way with `hover_flight_time_s` (take-off + landing, before
  arming) and `painting_flight_time_s` (from the hover: transit, painting, landing).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from mission.config import Geofence, SafetyLimits
from mission.errors import SafetyError
from mission.geo import geodetic_to_enu
from mission.model import GeoPoint, MissionItem, VehicleMission
from mission.timing import discrete_kinematics

_REL_TOL = 1e-6


def points_in_polygon(pts_xy: np.ndarray, poly_xy: np.ndarray) -> np.ndarray:
    """(N,) bool: even-odd rule, points (N, 2) inside the polygon (M, 2) (boundary: either)."""
    x, y = pts_xy[:, 0][:, None], pts_xy[:, 1][:, None]
    x1, y1 = poly_xy[:, 0][None, :], poly_xy[:, 1][None, :]
    x2, y2 = np.roll(poly_xy[:, 0], -1)[None, :], np.roll(poly_xy[:, 1], -1)[None, :]
    crosses = (y1 > y) != (y2 > y)
    with np.errstate(divide="ignore", invalid="ignore"):
        xint = x1 + (y - y1) * (x2 - x1) / (y2 - y1)
    return (crosses & (x < xint)).sum(axis=1) % 2 == 1


def check_mission(vm: VehicleMission, origin: GeoPoint, limits: SafetyLimits,
                  geofence: Geofence | None = None, painting_s: float | None = None) -> dict:
    """Run every check on one vehicle's mission; raise SafetyError or return {check: result}.
    `painting_s`: the painted part's time if known better than the trajectory's (e.g. PX4's
    `px4_stroke_time_s`); the battery check takes the longer of the two."""
    vid = vm.vehicle_id
    traj = vm.trajectory
    t, pos = traj.t_s, traj.pos_enu_m
    home_enu = geodetic_to_enu(vm.home.lat_deg, vm.home.lon_deg, vm.home.alt_amsl_m, origin)[0]
    rel = pos - home_enu
    out: dict = {}

    n_items = len(vm.items)
    if n_items > limits.max_items:
        raise SafetyError(f"vehicle {vid}: {n_items} mission items exceed the limit of "
                          f"{limits.max_items}", check="item_count", vehicle_id=vid,
                          value=n_items, limit=limits.max_items)
    out["item_count"] = {"ok": True, "value": n_items, "limit": limits.max_items}

    def first_over(values: np.ndarray, limit: float, name: str, unit: str, what: str) -> None:
        bad = np.flatnonzero(values > limit * (1 + _REL_TOL) + 1e-12)
        if bad.size:
            i = int(bad[0])
            ti = float(t[min(i, len(t) - 1)])
            raise SafetyError(f"vehicle {vid}: {what} {values[i]:.3f} {unit} at t={ti:.2f} s "
                              f"exceeds the limit {limit:g} {unit}", check=name, vehicle_id=vid,
                              t_s=ti, value=float(values[i]), limit=limit)
        out[name] = {"ok": True, "value": float(values.max()) if values.size else 0.0,
                     "limit": limit}

    if len(t) >= 2:
        u, acc = discrete_kinematics(t, pos)
        first_over(np.linalg.norm(u, axis=1), limits.max_speed_m_s, "speed", "m/s", "speed")
        first_over(np.linalg.norm(acc, axis=1), limits.max_acc_m_s2, "acceleration", "m/s²",
                   "acceleration")
    dist = np.linalg.norm(rel[:, :2], axis=1)
    first_over(dist, limits.max_distance_from_home_m, "distance_from_home", "m",
               "horizontal distance from home")

    low = np.flatnonzero(rel[:, 2] < limits.min_alt_rel_home_m - 1e-9)
    if low.size:
        i = int(low[0])
        raise SafetyError(f"vehicle {vid}: altitude {rel[i, 2]:.2f} m above home at "
                          f"t={t[i]:.2f} s is below the minimum {limits.min_alt_rel_home_m:g} m",
                          check="min_altitude", vehicle_id=vid, t_s=float(t[i]),
                          value=float(rel[i, 2]), limit=limits.min_alt_rel_home_m)
    out["min_altitude"] = {"ok": True, "value": float(rel[:, 2].min()),
                           "limit": limits.min_alt_rel_home_m}

    if geofence is not None:
        out["geofence"] = _check_fence(vm, origin, geofence, t, pos, rel)
    paint = max(traj.duration_s, painting_s or 0.0)
    phases = flight_time_s(vm.items, vm.home, paint, limits, vm.cruise_speed_m_s)
    out["battery"] = check_battery(vid, phases, limits)
    return out


NAV_WAYPOINT, NAV_RETURN_TO_LAUNCH, NAV_LAND, NAV_TAKEOFF, DO_CHANGE_SPEED = 16, 20, 21, 22, 178
_POSITIONAL = (NAV_WAYPOINT, NAV_LAND, NAV_TAKEOFF)
_FRAME_GLOBAL_INT = 5


def _items_rel_home(items: Sequence[MissionItem], home: GeoPoint) -> np.ndarray:
    """(N, 3) ENU metres of positional items relative to home, in one pymap3d call; lat/lon
    0 (e.g. NAV_TAKEOFF / NAV_LAND "here") → straight above home."""
    if not items:
        return np.empty((0, 3))
    z = np.array([float(it.z) for it in items])
    amsl = np.array([it.frame == _FRAME_GLOBAL_INT for it in items])
    alt = np.where(amsl, z, home.alt_amsl_m + z)  # relative frames: z above home
    here = np.array([it.x == 0 and it.y == 0 for it in items])
    lat = np.where(here, home.lat_deg, np.array([it.x / 1e7 for it in items]))
    lon = np.where(here, home.lon_deg, np.array([it.y / 1e7 for it in items]))
    return np.atleast_2d(geodetic_to_enu(lat, lon, alt, home))


def flight_time_s(items, home: GeoPoint, painting_s: float, limits: SafetyLimits,
                  cruise_speed_m_s: float) -> dict:
    """Estimated duration of each phase of a mission, seconds: {"takeoff", "transit",
    "painting", "end", "total", "end_action"}.

    takeoff: climb to NAV_TAKEOFF's altitude at `limits.climb_speed_m_s` (PX4 MPC_TKO_SPEED);
    transit: straight from there to the first waypoint at the first commanded speed
    (DO_CHANGE_SPEED before it, else `cruise_speed_m_s`); painting: given (first to last
    waypoint); end: NAV_LAND = fly to its point at the last speed, descend at
    `limits.descent_speed_m_s` (MPC_LAND_SPEED, the slowest PX4 descent: conservative);
    RETURN_TO_LAUNCH = climb to `limits.rtl_return_alt_m` if below, return home, descend;
    neither (hold) = 0 (the operator lands it: the reserve must cover that).
    """
    if not (cruise_speed_m_s > 0):
        raise SafetyError(f"cruise speed must be > 0 m/s, got {cruise_speed_m_s!r}",
                          check="battery")
    speed = cruise_speed_m_s
    first_speed = None
    takeoff = transit = end = 0.0
    end_action = "hold"
    after_takeoff: np.ndarray | None = None
    first_wp = last_wp = None
    items = [it for it in items if it.mission_type == 0]
    positional = [it for it in items if it.command in _POSITIONAL]
    rel = dict(zip((id(it) for it in positional), _items_rel_home(positional, home),
                   strict=True))
    for it in items:
        if it.command == DO_CHANGE_SPEED and it.param2 > 0:
            speed = float(it.param2)
        elif it.command == NAV_TAKEOFF:
            up = max(float(rel[id(it)][2]), 0.0)
            takeoff = up / limits.climb_speed_m_s
            after_takeoff = np.array([0.0, 0.0, up])
        elif it.command == NAV_WAYPOINT:
            p = rel[id(it)]
            if first_wp is None:
                first_wp, first_speed = p, speed
            last_wp = p
        elif it.command in (NAV_LAND, NAV_RETURN_TO_LAUNCH) and last_wp is not None:
            if it.command == NAV_LAND:
                # lat/lon 0: land where it is
                p = last_wp if (it.x == 0 and it.y == 0) else rel[id(it)]
                end = (float(np.linalg.norm(p[:2] - last_wp[:2])) / speed
                       + max(float(last_wp[2]), 0.0) / limits.descent_speed_m_s)
                end_action = "land"
            else:
                up = max(float(last_wp[2]), 0.0)
                climb = max(limits.rtl_return_alt_m - up, 0.0) / limits.climb_speed_m_s
                end = (climb + float(np.linalg.norm(last_wp[:2])) / speed
                       + max(up, limits.rtl_return_alt_m) / limits.descent_speed_m_s)
                end_action = "rtl"
    if first_wp is not None and after_takeoff is not None:
        transit = float(np.linalg.norm(first_wp - after_takeoff)) / (first_speed or speed)
    total = takeoff + transit + float(painting_s) + end
    return {"takeoff": round(takeoff, 3), "transit": round(transit, 3),
            "painting": round(float(painting_s), 3), "end": round(end, 3),
            "end_action": end_action, "total": total}


def hover_flight_time_s(alt_rel_home_m: float, limits: SafetyLimits) -> dict:
    """`flight_time_s`'s phases for a take-off to `alt_rel_home_m` (climb at
    `limits.climb_speed_m_s`) and a landing straight down from there (`limits.descent_speed_m_s`):
    the least a vehicle must be able to fly before it is armed (the live loop's take-off)."""
    up = max(float(alt_rel_home_m), 0.0)
    takeoff, end = up / limits.climb_speed_m_s, up / limits.descent_speed_m_s
    return {"takeoff": round(takeoff, 3), "transit": 0.0, "painting": 0.0,
            "end": round(end, 3), "end_action": "land", "total": takeoff + end}


def painting_flight_time_s(painting_s: float, here_enu_m, start_enu_m, top_rel_home_m: float,
                           speed_m_s: float, limits: SafetyLimits) -> dict:
    """`flight_time_s`'s phases for a painting flown from the hover: transit straight from
    `here_enu_m` to the trajectory's first point `start_enu_m` (ENU metres) at `speed_m_s`, the
    painting (`painting_s`, the planned trajectory's duration), then a landing straight down from
    the painting's highest point, `top_rel_home_m` above home, at `limits.descent_speed_m_s`
    (conservative: the painting ends at or below it). No take-off: the vehicle is airborne."""
    if not (speed_m_s > 0):
        raise SafetyError(f"transit speed must be > 0 m/s, got {speed_m_s!r}", check="battery")
    d = float(np.linalg.norm(np.asarray(start_enu_m, dtype=float)
                             - np.asarray(here_enu_m, dtype=float)))
    transit = d / speed_m_s
    end = max(float(top_rel_home_m), 0.0) / limits.descent_speed_m_s
    paint = max(float(painting_s), 0.0)
    return {"takeoff": 0.0, "transit": round(transit, 3), "painting": round(paint, 3),
            "end": round(end, 3), "end_action": "land", "total": transit + paint + end}


def check_battery(vehicle_id: int | None, phases: dict, limits: SafetyLimits,
                  charge_frac: float | None = None) -> dict:
    """Raise SafetyError(check="battery") unless the flight (`flight_time_s(...)["total"]`) fits
    in `limits.endurance_s * (charge - limits.battery_reserve_frac)`; charge None = full (1.0,
    plan time). Returns the summary entry (value = flight seconds, limit = usable seconds)."""
    charge = 1.0 if charge_frac is None else float(charge_frac)
    if not 0.0 <= charge <= 1.0:
        raise SafetyError(f"vehicle {vehicle_id}: battery charge {charge!r} is not a fraction "
                          f"0..1", check="battery", vehicle_id=vehicle_id, value=charge)
    need = float(phases["total"])
    usable = limits.endurance_s * (charge - limits.battery_reserve_frac)
    if need > usable:
        raise SafetyError(
            f"vehicle {vehicle_id}: battery margin too small: the flight takes {need:.0f} s "
            f"(take-off {phases['takeoff']:.0f} s, transit {phases['transit']:.0f} s, painting "
            f"{phases['painting']:.0f} s, {phases['end_action']} {phases['end']:.0f} s) but "
            f"{charge:.0%} charge of a {limits.endurance_s:g} s battery keeping a "
            f"{limits.battery_reserve_frac:.0%} reserve leaves {max(usable, 0.0):.0f} s",
            check="battery", vehicle_id=vehicle_id, value=need, limit=usable)
    return {"ok": True, "value": round(need, 3), "limit": round(usable, 3),
            "charge_frac": charge, "reserve_frac": limits.battery_reserve_frac,
            "endurance_s": limits.endurance_s,
            "phases_s": {k: v for k, v in phases.items() if k != "total"}}


def _check_fence(vm: VehicleMission, origin: GeoPoint, fence: Geofence, t: np.ndarray,
                 pos: np.ndarray, rel: np.ndarray) -> dict:
    vid = vm.vehicle_id
    poly = np.array(fence.polygon_latlon_deg, dtype=float)
    if poly.ndim != 2 or len(poly) < 3:
        raise SafetyError(f"geofence polygon needs at least 3 vertices, has {len(poly)}",
                          check="geofence", vehicle_id=vid)
    poly_enu = geodetic_to_enu(poly[:, 0], poly[:, 1], np.full(len(poly), origin.alt_amsl_m),
                               origin)[:, :2]
    inside = points_in_polygon(pos[:, :2], poly_enu)
    if not inside.all():
        i = int(np.flatnonzero(~inside)[0])
        raise SafetyError(f"vehicle {vid}: position E{pos[i, 0]:.2f} N{pos[i, 1]:.2f} m at "
                          f"t={t[i]:.2f} s is outside the geofence polygon", check="geofence",
                          vehicle_id=vid, t_s=float(t[i]))
    items = [it for it in vm.items if it.x or it.y]
    if items:
        lat = np.array([it.x for it in items]) / 1e7
        lon = np.array([it.y for it in items]) / 1e7
        ins = points_in_polygon(geodetic_to_enu(lat, lon, np.full(len(lat), origin.alt_amsl_m),
                                                origin)[:, :2], poly_enu)
        if not ins.all():
            it = items[int(np.flatnonzero(~ins)[0])]
            raise SafetyError(f"vehicle {vid}: mission item {it.seq} is outside the geofence "
                              f"polygon", check="geofence", vehicle_id=vid, item=it.seq)
    for name, bad, limit in (
        ("geofence_max_alt", rel[:, 2] > fence.max_alt_rel_home_m + 1e-9, fence.max_alt_rel_home_m),
        ("geofence_min_alt", rel[:, 2] < fence.min_alt_rel_home_m - 1e-9, fence.min_alt_rel_home_m),
    ):
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise SafetyError(f"vehicle {vid}: altitude {rel[i, 2]:.2f} m above home at "
                              f"t={t[i]:.2f} s is outside the geofence altitude band "
                              f"({name}: {limit:g} m)", check=name, vehicle_id=vid,
                              t_s=float(t[i]), value=float(rel[i, 2]), limit=limit)
    return {"ok": True, "vertices": len(poly), "min_alt_rel_home_m": fence.min_alt_rel_home_m,
            "max_alt_rel_home_m": fence.max_alt_rel_home_m}
