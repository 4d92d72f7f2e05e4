"""What fly_summary.json says about a flight, vehicle by vehicle (`flight_summary`): the state
and why, the time vs plan, the deviation from the planned path, battery, light, link quality,
parameters and the end action.

Time vs plan: `planned_duration_s` is the honest plan — in mission mode PX4's time with the
stroke's parameters (`mission.px4_tuning.px4_stroke_time_s`: stops at corners, waypoint speed
caps, holds), offboard the streamed schedule's length; `nominal_duration_s` is length /
commanded speed; `time_vs_plan` = painted / planned; `behind_schedule_max_s` compares each
waypoint's reach time with PX4's planned one. Written to disk by `fly_summary`.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from gcs_plugin.swarm.fleet import FlightState, SwarmController, VehicleTrack
from gcs_plugin.swarm.flight_record import deviation_stats
from mission.items import NAV_WAYPOINT
from mission.mission_paths import acceptance_radius_m, waypoint_plan_from_items
from mission.px4_tuning import px4_waypoint_times_s

if TYPE_CHECKING:
    from gcs_plugin.swarm.fly_options import FlyOptions
    from gcs_plugin.swarm.fly_run import FlyVehicle


def flight_summary(swarm: SwarmController, vs: dict[str, FlyVehicle], opts: FlyOptions,
                   start_spread_s: float, total_s: float) -> dict:
    """The flight's summary: one entry per vehicle, the mode, policy and start spread."""
    out = [_vehicle_entry(name, v, swarm.tracks.get(name), opts) for name, v in vs.items()]
    return {"mode": opts.mode, "policy": opts.policy.value, "corridor_m": opts.corridor_m,
            "start_spread_s": _r(start_spread_s, 4),
            "total_s": _r(total_s), "vehicles": out,
            "failed": [e["vehicle"] for e in out if not e["ok"]]}


def _vehicle_entry(name: str, v: FlyVehicle, tr: VehicleTrack | None, opts: FlyOptions) -> dict:
    entry: dict = {"id": v.plan.vehicle_id, "vehicle": name, "network": v.plan.network,
                   "system_id": v.plan.system_id, "mode": opts.mode,
                   "items_total": len(v.plan.items)}
    state = tr.state.value if tr else "not started"
    ok = v.ok and tr is not None and tr.state is FlightState.FINISHED
    reason = (v.error and f"{v.failed_step}: {v.error}") or (tr.reason if tr else "")
    if tr is not None and tr.state is not FlightState.FINISHED and not reason:
        reason = tr.state.value
    entry.update(ok=ok, state=state if v.ok else "failed", reason=reason)
    # Offboard flights upload no mission: items reached has no meaning there.
    entry["items_reached"] = None if opts.mode == "offboard" else (
        tr.items_reached if tr else 0)
    t0 = tr.started_s if tr else None
    t1 = tr.finished_s if tr else None
    entry["duration_s"] = _r(t1 - t0) if (t0 and t1) else None
    # The painted part: from the first waypoint reached to the last one.
    p0, p1 = _painted_window(v, tr)
    planned_s = planned_duration_s(v)
    entry["planned_path_m"] = _r(_path_length(v.path_enu_m))
    entry["planned_duration_s"] = _r(planned_s)
    entry["nominal_duration_s"] = _r(nominal_duration_s(v))
    flown_s = (p1 - p0) if (p0 is not None and p1 is not None) else None
    entry["painted_duration_s"] = _r(flown_s)
    entry["behind_schedule_max_s"] = _r(_behind_schedule_max_s(v, tr))
    entry["time_vs_plan"] = _r(flown_s / planned_s) if (flown_s and planned_s) else None
    entry.update(_deviation_entry(v, p0, p1))
    entry["battery"] = v.battery
    entry["light_output"] = v.light_output
    entry["light_commands"] = v.light_commands
    entry["reconnects"] = tr.reconnects if tr else 0
    entry["events"] = list(tr.events) if tr else []
    entry.update(_health_entry(v, tr))
    return entry


def _deviation_entry(v: FlyVehicle, p0: float | None, p1: float | None) -> dict:
    """The flown positions of the painted window against the planned path."""
    dev = None
    if v.recorder is not None and v.path_enu_m is not None and len(v.path_enu_m):
        flown = v.recorder.enu_between(p0, p1) if p0 is not None else np.empty((0, 3))
        if len(flown):
            dev = deviation_stats(flown, v.path_enu_m)
    return {"deviation_mean_m": _r(dev.mean_m) if dev else None,
            "deviation_max_m": _r(dev.max_m) if dev else None,
            "deviation_rmse_m": _r(dev.rmse_m) if dev else None,
            "deviation_samples": dev.n_samples if dev else 0}


def _health_entry(v: FlyVehicle, tr: VehicleTrack | None) -> dict:
    """Upload retries, link quality, battery in flight, parameters and the end action."""
    q = v.recorder.link_quality() if v.recorder is not None else None
    return {
        "upload_retries": getattr(v.link, "transfer_retries", None),
        "link": {"position_samples": q.position_samples, "rate_hz": _r(q.rate_hz, 2),
                 "max_gap_s": _r(q.max_gap_s)} if q else None,
        "battery_last_frac": _r(tr.battery_frac) if tr is not None else None,
        "params": None if v.params_restored is None else {
            "tuned": v.stroke_params, "own": v.previous_params, "restored": v.params_restored,
            "restored_from_interrupted_run": v.params_restored_from_file,
            "saved_file": str(v.params_file) if v.params_file else None},
        "end": v.end.as_dict() if v.end is not None else None,
    }


def _painted_window(v: FlyVehicle, tr: VehicleTrack | None) -> tuple[float | None, float | None]:
    if tr is None:
        return None, None
    if v.stream_start_s is not None:
        return v.stream_start_s, v.stream_end_s
    wp = [it.seq for it in v.plan.items if it.command == NAV_WAYPOINT]
    if not wp:
        return None, None
    times = tr.progress_times
    after_first = [t for k, t in times.items() if k > wp[0]]
    after_last = [t for k, t in times.items() if k > wp[-1]]
    t0 = min(after_first) if after_first else None
    t1 = min(after_last) if after_last else (tr.finished_s if t0 is not None else None)
    return t0, t1


def stroke_timing(v: FlyVehicle):
    """(waypoint plan, PX4 parameters, acceptance radius) of a mission-mode stroke, or None."""
    if v.origin is None or v.path_enu_m is None or len(v.path_enu_m) < 2:
        return None
    wp = waypoint_plan_from_items(v.plan.items, v.origin, v.origin, v.plan.cruise_speed_m_s)
    return wp, v.stroke_params, acceptance_radius_m(v.plan.items)


def _behind_schedule_max_s(v: FlyVehicle, tr: VehicleTrack | None) -> float | None:
    """Mission mode: the largest lag of a waypoint's reach time behind PX4's planned time
    (`mission.px4_tuning.px4_waypoint_times_s`), counted from the first waypoint (reached = MAVSDK's
    `current` moved past it)."""
    if tr is None or v.stream_start_s is not None or v.schedule_s is not None:
        return None
    wp_seq = [it.seq for it in v.plan.items if it.command == NAV_WAYPOINT]
    timing = stroke_timing(v)
    if len(wp_seq) < 2 or timing is None:
        return None
    planned = px4_waypoint_times_s(*timing)

    def reached(seq: int) -> float | None:
        after = [t for k, t in tr.progress_times.items() if k > seq]
        return min(after) if after else None

    t0 = reached(wp_seq[0])
    if t0 is None:
        return None
    lags = [reached(q) - t0 - (planned[k] - planned[0]) for k, q in enumerate(wp_seq)
            if k > 0 and reached(q) is not None]
    return max(lags) if lags else None


def planned_duration_s(v: FlyVehicle) -> float | None:
    """The honest planned time of the painted part: offboard, the streamed schedule's length;
    mission mode, what PX4 needs from the first to the last waypoint with the stroke's
    parameters (`mission.px4_tuning.px4_stroke_time_s`: stops at corners, speed caps, holds)."""
    if v.schedule_s is not None:
        return v.schedule_s
    timing = stroke_timing(v)
    if timing is None:
        return None
    from mission.px4_tuning import px4_stroke_time_s

    return px4_stroke_time_s(*timing)


def nominal_duration_s(v: FlyVehicle) -> float | None:
    """First to last waypoint at the commanded leg speeds (DO_CHANGE_SPEED), holds included:
    length / speed, which ignores PX4's stops (at 2 m/s a square takes ~1.7x that)."""
    if v.path_enu_m is None or len(v.path_enu_m) < 2 or v.origin is None:
        return None
    wp = waypoint_plan_from_items(v.plan.items, v.origin, v.origin, v.plan.cruise_speed_m_s)
    seg = np.linalg.norm(np.diff(wp.pos_enu_m, axis=0), axis=1)
    speed = np.maximum(wp.leg_speed_m_s, 1e-3)
    return float((seg / speed).sum() + wp.hold_s.sum())


def _path_length(path: np.ndarray | None) -> float:
    if path is None or len(path) < 2:
        return 0.0
    return float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())


def _r(x, nd: int = 3):
    if x is None:
        return None
    x = float(x)
    return round(x, nd) if math.isfinite(x) else None
