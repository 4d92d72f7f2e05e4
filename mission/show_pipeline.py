"""The multi-vehicle pipeline at drone-show scale: a drawing → `mission.show_plan` → checked
missions, built once per family of translated vehicles (see `mission.show_plan`).

Order, cheapest first, so that a plan that must fail fails in seconds:

1. counts and the battery: a lower bound of the flight of the vehicle that flies the highest
   slot (its painting, the climb from the highest home to it, the descent from its end) against
   the usable endurance: `SafetyError(check="battery")` before any assignment;
2. the layout (slots, take-off and landing columns; `mission.show_plan.check_layout`);
3. assignment, families, the independent separation check (`mission.show_plan.plan_show`);
4. per family: waypoints and items within PX4's item limit, PX4's timing and the sync holds
   (`mission.start_sync`, over one representative per family: members share their timing), the
   safety checks of `mission.safety.check_mission` on the representative (speed, acceleration,
   altitude, distance from home and battery are the same for every member: their flight and
   their home move together), and the geofence on every sample of every member;
5. per vehicle: its items are the representative's with the positions moved by its offset
   (one pymap3d call per family), so no per-vehicle waypoint fit or PX4 timing model runs.

The result is the same `PlanResult` (missions ids 1..N) and summary as
`mission.swarm_pipeline.plan_swarm_drawing`, plus "families", "verification" ("translation":
exact from the offsets; "grid": the streamed grid check), "takeoff" and "landing" (simultaneous,
vertical in each vehicle's column, with the columns' verified separation).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from mission.assignment import chain
from mission.config import PlanConfig
from mission.errors import PlanError, SafetyError
from mission.geo import enu_to_geodetic, geodetic_to_enu, to_e7
from mission.items import NAV_LAND, NAV_TAKEOFF, NAV_WAYPOINT, fence_items
from mission.model import Drawing, GeoPoint, MissionItem, Trajectory, VehicleMission
from mission.pipeline import PlanResult, trajectories_for_drawing
from mission.px4_tuning import px4_params_for, px4_stroke_time_s, speed_capped_legs
from mission.safety import _check_fence, check_mission
from mission.show_plan import Family, Progress, ShowPlan, _no_progress, plan_show
from mission.simplify import fit_item_budget
from mission.start_sync import synchronize_starts
from mission.swarm import SwarmConfig, copy_offsets
from mission.swarm_pipeline import default_homes_enu, field_within_limits


def check_battery_bound(whole: Trajectory, offsets: np.ndarray, homes: np.ndarray,
                        cfg: PlanConfig) -> dict:
    """Lower bound of the longest flight (see the module docstring); SafetyError when even it
    does not fit in the usable endurance."""
    lim = cfg.limits
    top = int(np.argmax(offsets[:, 2]))
    climb = max(float(whole.pos_enu_m[0, 2] + offsets[top, 2] - homes[:, 2].max()), 0.0)
    descent = max(float(whole.pos_enu_m[-1, 2] + offsets[top, 2] - homes[:, 2].max()), 0.0)
    phases = {"takeoff": climb / lim.climb_speed_m_s, "painting": whole.duration_s,
              "end": descent / lim.descent_speed_m_s}
    need = sum(phases.values())
    usable = lim.endurance_s * (1.0 - lim.battery_reserve_frac)
    if need > usable:
        raise SafetyError(
            f"battery margin too small: the vehicle flying the highest slot ({climb:.0f} m "
            f"above the highest home) needs at least {need:.0f} s (take-off "
            f"{phases['takeoff']:.0f} s, painting {phases['painting']:.0f} s, landing "
            f"{phases['end']:.0f} s) but a {lim.endurance_s:g} s battery keeping a "
            f"{lim.battery_reserve_frac:.0%} reserve leaves {usable:.0f} s",
            check="battery", value=need, limit=usable)
    return {"lower_bound_s": round(need, 3), "limit_s": round(usable, 3)}


HOME_LAYOUTS = ("grid", "under", "layered")


def pad_homes(layout: str, whole: Trajectory, offsets: np.ndarray, cfg: PlanConfig) -> np.ndarray:
    """(n, 3) ENU pads, pad i for slot i, on the ground at the plan home's height.

    under: straight below each slot's first point: every vehicle climbs vertically into its slot,
    all at once (horizontal formations; the take-off columns are the slots' spacing apart).
    layered: a vertical formation laid flat on the ground behind itself (away from the side the
    drawing faces, `heading_deg`): a slot h metres above the lowest row has its pad h metres
    behind the wall, so each row climbs to its own altitude and flies straight to the wall in
    its own layer, one row's spacing above the rows below it.
    """
    h = cfg.home_point
    ground = float(geodetic_to_enu(h.lat_deg, h.lon_deg, h.alt_amsl_m, cfg.origin)[0][2])
    starts = whole.pos_enu_m[0] + offsets
    pads = starts.copy()
    if layout == "layered":
        a = math.radians(cfg.heading_deg)
        back = -np.array([math.sin(a), math.cos(a)])
        pads[:, :2] += (starts[:, 2] - starts[:, 2].min())[:, None] * back[None, :]
    elif layout != "under":
        raise PlanError(f"home layout {layout!r} is not one of {HOME_LAYOUTS}")
    pads[:, 2] = ground
    return pads


def plan_show_drawing(drawing: Drawing, cfg: PlanConfig, n_vehicles: int, swarm: SwarmConfig,
                      homes_enu_m: np.ndarray | None = None, home_spacing_m: float | None = None,
                      progress: Progress = _no_progress,
                      home_layout: str = "grid") -> tuple[PlanResult, ShowPlan]:
    """Plan `drawing` for `n_vehicles` copies (see the module docstring); ids 1..N.
    home_layout: "grid" (a ground grid around the plan home, `home_spacing_m`) or a pad
    layout of `pad_homes` ("under", "layered"); ignored when `homes_enu_m` is given."""
    trajs = trajectories_for_drawing(drawing, cfg)
    swarm = field_within_limits(swarm, cfg)
    whole = chain(list(trajs), swarm.transit_speed_m_s, swarm.transit_acc_m_s2)
    offsets = copy_offsets(swarm, n_vehicles)
    given = homes_enu_m is not None
    pads = not given and home_layout != "grid"
    if pads:
        homes_enu_m = pad_homes(home_layout, whole, offsets, cfg)
    elif homes_enu_m is None:
        spacing = home_spacing_m or max(swarm.spacing_m, 2.0 * swarm.min_separation_m)
        homes_enu_m = default_homes_enu(n_vehicles, cfg, spacing)
    homes = np.asarray(homes_enu_m, dtype=float)
    bound = check_battery_bound(whole, offsets, homes, cfg)
    plan = plan_show(trajs, n_vehicles, homes, swarm, progress, home_of_slot=pads)
    lat, lon, alt = enu_to_geodetic(homes, cfg.origin)
    home_pts = [GeoPoint(float(a), float(b), float(c)) for a, b, c in zip(lat, lon, alt,
                                                                          strict=True)]
    result = show_missions(plan, cfg, home_pts, homes, progress)
    s = result.summary
    s["battery_lower_bound"] = bound
    s.update(show_summary(plan, swarm))
    s["home_layout"] = "custom" if given else home_layout
    return result, plan


def show_summary(plan: ShowPlan, swarm: SwarmConfig) -> dict:
    def fin(x: float | None) -> float | None:
        return None if x is None or not math.isfinite(x) else round(float(x), 4)

    r = plan.report
    return {
        "min_separation_m": fin(r.min_separation_m),
        "min_separation_limit_m": plan.min_separation_limit_m,
        "worst_pair": list(r.worst_pair) if r.worst_pair else None,
        "worst_t_s": fin(r.worst_t_s),
        "min_obstacle_clearance_m": fin(r.min_obstacle_clearance_m),
        "worst_obstacle": list(r.worst_obstacle) if r.worst_obstacle else None,
        "max_deviation_m": [fin(d) for d in plan.max_deviation_m],
        "verification": plan.extra.get("verification"),
        "families": len(plan.families),
        "takeoff": {"mode": "simultaneous", "vertical_columns": True,
                    "min_column_separation_m": plan.layout["min_takeoff_columns_separation_m"]},
        "landing": {"mode": "simultaneous", "vertical_columns": True,
                    "min_column_separation_m": plan.layout["min_landing_columns_separation_m"]},
        "swarm": {"vehicles": plan.n_vehicles, "formation": swarm.formation,
                  "spacing_m": swarm.spacing_m, "share": swarm.share,
                  "obstacles": [o.describe() for o in swarm.obstacles],
                  "obstacle_clearance_m": swarm.clearance_m,
                  "min_slot_separation_m": plan.layout["min_slots_separation_m"],
                  "work_index": plan.work_index.tolist()},
    }


def _rep_missions(plan: ShowPlan, cfg: PlanConfig, homes: list[GeoPoint], progress: Progress):
    """Per family: (mission, waypoints, fit info) of its first member, with the sync holds."""
    fence = fence_items(cfg.geofence.polygon_latlon_deg) if cfg.geofence is not None else ()
    built = []
    for g, f in enumerate(plan.families):
        rep = int(f.members[0])
        wp, items, info = fit_item_budget(f.template, cfg, homes[rep])
        built.append((VehicleMission(rep + 1, items, homes[rep], f.template, cfg.speed_m_s,
                                     fence), wp, info))
        progress("missions", g + 1, len(plan.families))
    sync = None
    if plan.n_vehicles > 1:
        ms, ws, sync = synchronize_starts([b[0] for b in built], [b[1] for b in built], cfg)
        built = [(m, w, b[2]) for m, w, b in zip(ms, ws, built, strict=True)]
    return built, sync


def show_missions(plan: ShowPlan, cfg: PlanConfig, homes: list[GeoPoint],
                  homes_enu_m: np.ndarray, progress: Progress = _no_progress) -> PlanResult:
    """Checked missions for every vehicle of `plan` (module docstring steps 4 and 5)."""
    built, sync = _rep_missions(plan, cfg, homes, progress)
    n = plan.n_vehicles
    missions: list = [None] * n
    wps: list = [None] * n
    params: list = [None] * n
    vehicles: list = [None] * n
    checks: dict = {}
    fam_checks = []
    for g, (f, (vm, wp, info)) in enumerate(zip(plan.families, built, strict=True)):
        chk = check_mission(vm, cfg.origin, cfg.limits, None,
                            painting_s=px4_stroke_time_s(wp, None, cfg.acceptance_radius_m))
        fam_checks.append(chk)
        p = px4_params_for(wp)
        capped = speed_capped_legs(wp, p)
        member_items = _member_items(vm.items, wp, f, homes, cfg)
        for j, v in enumerate(f.members.tolist()):
            traj = f.trajectory(j)
            if cfg.geofence is not None:
                chk_v = {**chk, "geofence": _check_fence(
                    replace(vm, vehicle_id=v + 1, trajectory=traj, home=homes[v]), cfg.origin,
                    cfg.geofence, traj.t_s, traj.pos_enu_m,
                    traj.pos_enu_m - homes_enu_m[v])}
            else:
                chk_v = chk
            checks[f"vehicle_{v + 1}"] = chk_v
            missions[v] = VehicleMission(v + 1, member_items[j], homes[v], traj,
                                         vm.cruise_speed_m_s, vm.fence_items)
            wps[v] = replace(wp, pos_enu_m=wp.pos_enu_m + f.offsets_enu_m[j])
            params[v] = p
            vehicles[v] = _vehicle_entry(v + 1, missions[v], wp, traj, info, p, capped,
                                         float(plan.max_deviation_m[v]))
        progress("checks", g + 1, len(plan.families))
    if sync is not None:
        rep_of = {int(f.members[0]) + 1: f for f in plan.families}
        holds, lag = {}, {}
        for vid, f in rep_of.items():
            for v in f.members.tolist():
                holds[v + 1] = sync["holds_s"][vid]
                lag[v + 1] = sync["residual_lag_s"][vid]
        sync = {"offset_s": sync["offset_s"], "holds_s": holds, "residual_lag_s": lag}
    summary = {"vehicles": vehicles, "checks": {"passed": True, **checks}, "start_sync": sync,
               "config": _config_json(cfg)}
    return PlanResult(tuple(missions), tuple(wps), tuple(params), summary)


def _vehicle_entry(vid: int, vm: VehicleMission, wp, traj: Trajectory, info: dict, p: dict,
                   capped: int, deviation_m: float) -> dict:
    pos = traj.pos_enu_m
    return {
        "id": vid, "items": len(vm.items), "waypoints": len(wp),
        "length_m": round(traj.length_m, 4), "duration_s": round(traj.duration_s, 4),
        "bounds_enu_m": [pos.min(axis=0).round(4).tolist(), pos.max(axis=0).round(4).tolist()],
        "max_deviation_m": round(info["max_deviation_m"], 4),
        "home": [vm.home.lat_deg, vm.home.lon_deg, vm.home.alt_amsl_m],
        "px4_params": p, "px4_speed_capped_legs": capped,
        "reference_deviation_m": round(deviation_m, 4),
    }


def _config_json(cfg: PlanConfig) -> dict:
    return {
        "origin": [cfg.origin.lat_deg, cfg.origin.lon_deg, cfg.origin.alt_amsl_m],
        "heading_deg": cfg.heading_deg, "canvas_width_m": cfg.canvas_width_m,
        "base_alt_m": cfg.base_alt_m, "speed_m_s": cfg.speed_m_s,
        "spacing_m": cfg.spacing_m, "max_acc_m_s2": cfg.max_acc_m_s2,
        "acceptance_radius_m": cfg.acceptance_radius_m,
        "altitude_frame": cfg.altitude_frame, "end_action": cfg.end_action,
        "light": cfg.light.to_json(),
    }


def _member_items(items: tuple[MissionItem, ...], wp, f: Family, homes: list[GeoPoint],
                  cfg: PlanConfig) -> list[tuple[MissionItem, ...]]:
    """Every member's items: the representative's, positions moved by the member's offset
    (the same items `mission.items.mission_items` makes for the moved waypoints)."""
    k, m = len(f.members), len(wp)
    pts = (wp.pos_enu_m[None, :, :] + f.offsets_enu_m[:, None, :]).reshape(-1, 3)
    lat, lon, alt = enu_to_geodetic(pts, cfg.origin)
    x, y = to_e7(lat).reshape(k, m).tolist(), to_e7(lon).reshape(k, m).tolist()
    alt = alt.reshape(k, m)
    out = []
    for j, v in enumerate(f.members.tolist()):
        home = homes[v]
        z = (alt[j] if cfg.altitude_frame == 5 else alt[j] - home.alt_amsl_m).tolist()
        xj, yj, w, row = x[j], y[j], 0, []
        for it in items:  # items without a position are shared (immutable)
            if it.command == NAV_WAYPOINT:
                it = _moved(it, xj[w], yj[w], z[w])
                w += 1
            elif it.command == NAV_TAKEOFF:
                it = _moved(it, int(to_e7(home.lat_deg)), int(to_e7(home.lon_deg)), z[0])
            elif it.command == NAV_LAND:
                it = _moved(it, xj[-1], yj[-1], z[-1])
            row.append(it)
        out.append(tuple(row))
    return out


def _moved(it: MissionItem, x: int, y: int, z: float) -> MissionItem:
    return MissionItem(it.seq, it.frame, it.command, it.param1, it.param2, it.param3, it.param4,
                       x, y, z, it.autocontinue, it.current, it.mission_type)
