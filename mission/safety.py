"""Safety checks a plan must pass before anything is written or sent.

Each check raises SafetyError(check=…, vehicle_id, item or t_s, value, limit) at the first
violation and returns a summary entry when it passes. Checked on the timed trajectory (every
sample, the kinematics of `mission.timing.discrete_kinematics`) and on the mission items:

- geofence: every sample and waypoint inside the inclusion polygon (ENU point-in-polygon after
  projecting the fence through pymap3d) and within its altitude band (relative to home);
- altitude: never below `limits.min_alt_rel_home_m` along the trajectory;
- speed and acceleration limits;
- item count ≤ `limits.max_items` (PX4 accepts 10000);
- horizontal distance from home ≤ `limits.max_distance_from_home_m`.
"""

from __future__ import annotations

import numpy as np

from mission.config import Geofence, SafetyLimits
from mission.errors import SafetyError
from mission.geo import geodetic_to_enu
from mission.model import GeoPoint, VehicleMission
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
                  geofence: Geofence | None = None) -> dict:
    """Run every check on one vehicle's mission; raise SafetyError or return {check: result}."""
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
    return out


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
