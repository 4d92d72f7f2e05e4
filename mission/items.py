"""MAVLink mission items (MISSION_ITEM_INT terms) for one vehicle's waypoints.

Item order (seq 0 is the first mission item; PX4 over MAVLink keeps home apart):

    [NAV_TAKEOFF at home, to the first waypoint's altitude]        optional
    DO_CHANGE_SPEED (pen-up speed), NAV_WAYPOINT (first point)
    for every further waypoint:
        DO_SET_ACTUATOR …          when the light changes at the waypoint just reached
                                   (DO_SET_SERVO only with LightConfig(command="servo"))
        DO_CHANGE_SPEED            when the next leg's speed differs from the current one
        NAV_WAYPOINT               param1 hold s, param2 acceptance radius m, param4 yaw deg
    NAV_LAND at the last point | NAV_RETURN_TO_LAUNCH | nothing (PX4 holds)

DO_CHANGE_SPEED: param1 = 1 (ground speed), param2 = m/s, param3 = −1 (throttle unchanged).
Speeds are rounded to `speed_step_m_s` so that noise does not cost items. Yaw is fixed (the
vehicle faces the audience, `heading_deg`), so PX4 does not turn at every corner.
"""

from __future__ import annotations

import math

import numpy as np

from mission.config import LightConfig, PlanConfig
from mission.errors import PlanError
from mission.geo import enu_to_geodetic, to_e7
from mission.model import GeoPoint, MissionItem
from mission.waypoints import WaypointPlan

NAV_WAYPOINT = 16
NAV_RETURN_TO_LAUNCH = 20
NAV_LAND = 21
NAV_TAKEOFF = 22
DO_CHANGE_SPEED = 178
DO_SET_SERVO = 183
DO_SET_ACTUATOR = 187
NAV_FENCE_POLYGON_VERTEX_INCLUSION = 5001
FRAME_MISSION = 2
FRAME_GLOBAL_INT = 5


def _speed_step(v: float, step: float) -> float:
    return max(step, round(v / step) * step)


def light_items(on: bool, color_rgb: tuple[int, int, int], cfg: PlanConfig) -> list[tuple]:
    """(command, param1, param2, param3, param4) tuples switching the light on (with colour) or
    off, as `cfg.light` says (DO_SET_ACTUATOR by default, DO_SET_SERVO on request)."""
    lc = cfg.light
    if lc.command == "servo":
        out = [(DO_SET_SERVO, float(lc.output), float(lc.pwm_on_us if on else lc.pwm_off_us),
                0.0, 0.0)]
        for servo, c in zip(lc.rgb_sets or (), color_rgb, strict=False):
            pwm = lc.pwm_off_us + (lc.pwm_on_us - lc.pwm_off_us) * (c / 255.0) if on \
                else lc.pwm_off_us
            out.append((DO_SET_SERVO, float(servo), float(round(pwm)), 0.0, 0.0))
        return out
    values = [math.nan] * 6                     # NaN: PX4 leaves that actuator set unchanged
    values[lc.actuator_set - 1] = 1.0 if on else -1.0
    for s, c in zip(lc.rgb_sets or (), color_rgb, strict=False):
        values[s - 1] = round(-1.0 + 2.0 * c / 255.0, 4) if on else -1.0
    if any(math.isfinite(v) for v in values[4:]):
        raise PlanError("DO_SET_ACTUATOR: this planner drives actuator sets 1..4 only "
                        "(sets 5/6 are the integer x/y fields of MISSION_ITEM_INT)")
    return [(DO_SET_ACTUATOR, *values[:4])]


def light_of_item(item: MissionItem, light: LightConfig) -> bool | None:
    """The light state an item commands (True on, False off), or None when it is no light
    item of `light` — the one decoder the ground station uses on loaded plans."""
    if item.command == DO_SET_ACTUATOR:
        v = (item.param1, item.param2, item.param3, item.param4)[light.actuator_set - 1] \
            if light.actuator_set <= 4 else math.nan
        return None if not math.isfinite(v) else v > 0.0
    if item.command == DO_SET_SERVO and int(item.param1) == light.output:
        return item.param2 > light.on_above_us
    return None


def mission_items(wp: WaypointPlan, colors_rgb: np.ndarray, cfg: PlanConfig,
                  home: GeoPoint, speed_step_m_s: float = 0.05) -> tuple[MissionItem, ...]:
    """The mission items for waypoints `wp` (positions ENU from cfg.origin).

    colors_rgb: (K−1, 3) light colour per leg. Altitudes in cfg.altitude_frame: AMSL for
    frame 5, relative to `home` for frame 6.
    """
    lat, lon, alt_amsl = enu_to_geodetic(wp.pos_enu_m, cfg.origin)
    z = alt_amsl if cfg.altitude_frame == FRAME_GLOBAL_INT else alt_amsl - home.alt_amsl_m
    x, y, z = to_e7(lat).tolist(), to_e7(lon).tolist(), np.asarray(z, dtype=float).tolist()
    hold_s, accept = wp.hold_s.tolist(), float(cfg.acceptance_radius_m)
    leg_light, leg_speed = wp.leg_light_on.tolist(), wp.leg_speed_m_s.tolist()
    frame = cfg.altitude_frame
    yaw = float(cfg.heading_deg % 360.0)
    rows: list[tuple] = []  # (frame, command, p1, p2, p3, p4, x, y, z)

    def nav(k: int) -> None:
        rows.append((frame, NAV_WAYPOINT, hold_s[k], accept, 0.0, yaw, x[k], y[k], z[k]))

    def do(cmd: int, p1: float, p2: float, p3: float = 0.0, p4: float = 0.0) -> None:
        rows.append((FRAME_MISSION, cmd, p1, p2, p3, p4, 0, 0, 0.0))

    if cfg.takeoff:
        hz = home.alt_amsl_m if frame == FRAME_GLOBAL_INT else 0.0
        rows.append((frame, NAV_TAKEOFF, 0.0, 0.0, 0.0, yaw, int(to_e7(home.lat_deg)),
                     int(to_e7(home.lon_deg)), z[0] if z else hz))
    current = _speed_step(cfg.pen_up_speed_m_s, speed_step_m_s)
    do(DO_CHANGE_SPEED, 1.0, current, -1.0)
    nav(0)
    light = False
    for k in range(1, len(wp) + 1):
        if k - 1 < len(leg_light):
            want = leg_light[k - 1]
            if want != light:
                c = tuple(int(v) for v in colors_rgb[k - 1])
                for cmd, p1, p2, p3, p4 in light_items(want, c, cfg):  # type: ignore[arg-type]
                    do(cmd, p1, p2, p3, p4)
                light = want
            v = _speed_step(leg_speed[k - 1], speed_step_m_s)
            if abs(v - current) > 1e-9:
                do(DO_CHANGE_SPEED, 1.0, v, -1.0)
                current = v
        if k < len(wp):
            nav(k)
    if light:
        for cmd, p1, p2, p3, p4 in light_items(False, (0, 0, 0), cfg):
            do(cmd, p1, p2, p3, p4)
    if cfg.end_action == "land":
        rows.append((frame, NAV_LAND, 0.0, 0.0, 0.0, yaw, x[-1], y[-1], z[-1]))
    elif cfg.end_action == "rtl":
        do(NAV_RETURN_TO_LAUNCH, 0.0, 0.0)
    return tuple(
        MissionItem(seq=i, frame=f, command=c, param1=p1, param2=p2, param3=p3, param4=p4,
                    x=xx, y=yy, z=zz, current=(i == 0))
        for i, (f, c, p1, p2, p3, p4, xx, yy, zz) in enumerate(rows))


def fence_items(polygon_latlon_deg: tuple[tuple[float, float], ...]) -> tuple[MissionItem, ...]:
    """Geofence inclusion polygon as MAV_MISSION_TYPE_FENCE items (param1 = vertex count)."""
    n = len(polygon_latlon_deg)
    return tuple(
        MissionItem(seq=i, frame=FRAME_GLOBAL_INT, command=NAV_FENCE_POLYGON_VERTEX_INCLUSION,
                    param1=float(n), x=int(to_e7(lat)), y=int(to_e7(lon)), mission_type=1,
                    current=(i == 0))
        for i, (lat, lon) in enumerate(polygon_latlon_deg))
