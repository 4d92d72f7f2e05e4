"""The path and timing a PX4 mission's items describe, rebuilt from the items themselves (a
`.plan` file or an uploaded mission): the waypoint polyline in ENU metres (`path_from_items`), a
constant-speed timing of it (`trajectory_from_path`), the `WaypointPlan` with leg speeds, lights,
corners and holds (`waypoint_plan_from_items`) and the acceptance radius (`acceptance_radius_m`).
Pure functions; `mission.mission_timeline` puts them on PX4's timing.
"""

from __future__ import annotations

import numpy as np
import pymap3d

from mission.config import LightConfig
from mission.errors import PlanError
from mission.items import light_of_item
from mission.model import GeoPoint, MissionItem, Trajectory

NAV_WAYPOINT = 16
DO_CHANGE_SPEED = 178
FRAME_GLOBAL_INT, FRAME_GLOBAL_RELATIVE_ALT_INT = 5, 6


def path_from_items(items: list[MissionItem] | tuple[MissionItem, ...], origin: GeoPoint,
                    home: GeoPoint | None = None) -> np.ndarray:
    """The planned path (N, 3) in ENU metres from `origin`: the mission's waypoints in order.

    Takeoff and land items are left out (the climb and descent are not painted); relative
    altitudes need `home`.
    """
    pts = []
    for it in items:
        if it.command != NAV_WAYPOINT:
            continue
        lat, lon = it.x / 1e7, it.y / 1e7
        if it.frame == FRAME_GLOBAL_INT:
            alt = it.z
        elif it.frame == FRAME_GLOBAL_RELATIVE_ALT_INT:
            if home is None:
                raise PlanError(f"item {it.seq}: relative altitude needs the home position")
            alt = home.alt_amsl_m + it.z
        else:
            raise PlanError(f"item {it.seq}: unsupported frame {it.frame} for a planned path")
        e, n, u = pymap3d.geodetic2enu(lat, lon, alt, origin.lat_deg, origin.lon_deg,
                                       origin.alt_amsl_m)
        pts.append((float(e), float(n), float(u)))
    return np.array(pts, dtype=float).reshape(-1, 3)


def trajectory_from_path(path_enu_m: np.ndarray, speed_m_s: float) -> Trajectory:
    """A constant-speed timing of a waypoint polyline (for offboard flights from a .plan file).

    The offboard schedule (`mission.setpoints`) makes it feasible (rest-to-rest at corners).
    """
    path = np.asarray(path_enu_m, dtype=float).reshape(-1, 3)
    seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
    keep = np.concatenate([[True], seg > 1e-6])
    path = path[keep]
    seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
    t = np.concatenate([[0.0], np.cumsum(seg / max(speed_m_s, 1e-3))])
    return Trajectory(t_s=t, pos_enu_m=path, light_on=np.ones(len(t), dtype=bool))


def waypoint_plan_from_items(items, origin: GeoPoint, home: GeoPoint | None = None,
                             cruise_speed_m_s: float = 1.0, light: LightConfig | None = None,
                             corner_angle_deg: float = 30.0):
    """Rebuild a `mission.waypoints.WaypointPlan` from uploaded items (a .plan file).

    Leg speeds follow DO_CHANGE_SPEED (param2; `cruise_speed_m_s` before the first), the light
    follows the plan's light items (`mission.items.light_of_item` with `light`, default
    DO_SET_ACTUATOR set 1), corners are the first and
    last waypoint and turns sharper than `corner_angle_deg`. `mission.px4_tuning.px4_params_for`
    takes it to choose the PX4 parameters for the flight.
    """
    from mission.waypoints import WaypointPlan

    light_cfg = light or LightConfig()
    speed, light = float(cruise_speed_m_s), False
    speeds, lights, holds = [], [], []
    n_wp = 0
    for it in items:
        if it.command == DO_CHANGE_SPEED and it.param2 > 0:
            speed = float(it.param2)
        elif (state := light_of_item(it, light_cfg)) is not None:
            light = state
        elif it.command == NAV_WAYPOINT:
            if n_wp > 0:
                speeds.append(speed)
                lights.append(light)
            holds.append(max(float(it.param1), 0.0))
            n_wp += 1
    pos = path_from_items(items, origin, home)
    k = len(pos)
    corner = np.zeros(k, dtype=bool)
    if k:
        corner[0] = corner[-1] = True
    if k >= 3:
        d1, d2 = np.diff(pos, axis=0)[:-1], np.diff(pos, axis=0)[1:]
        n1, n2 = np.linalg.norm(d1, axis=1), np.linalg.norm(d2, axis=1)
        cosang = np.einsum("ij,ij->i", d1, d2) / np.maximum(n1 * n2, 1e-12)
        corner[1:-1] = cosang < np.cos(np.radians(corner_angle_deg))
    return WaypointPlan(index=np.arange(k), pos_enu_m=pos,
                        leg_speed_m_s=np.array(speeds, dtype=float),
                        leg_light_on=np.array(lights, dtype=bool), corner=corner,
                        hold_s=np.array(holds, dtype=float).reshape(k), max_deviation_m=0.0)


def acceptance_radius_m(items, default_m: float = 2.0) -> float:
    """The waypoints' horizontal acceptance radius (param2; the median if they differ).
    PX4 uses NAV_ACC_RAD (default 2 m) for items with param2 = 0: `default_m`."""
    r = [float(it.param2) for it in items if it.command == NAV_WAYPOINT and it.param2 > 0]
    return float(np.median(r)) if r else float(default_m)
