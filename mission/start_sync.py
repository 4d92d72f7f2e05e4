"""Keep a swarm's missions in step with the timing their separation was verified on.

PX4 flies each mission on its own clock: vehicles whose take-off climbs or transits differ reach
their strokes at different moments, and two shares of one drawing that meet end to end (a split
circle) can then meet in space and time although the planner had them apart. So the planner
adds holds (NAV_WAYPOINT param1, which PX4 honours) at the sync points of every mission — the
first waypoint after take-off and each waypoint where the light comes on — so that every vehicle
leaves each sync point at its verified time plus one common offset (the largest lead PX4's
timing model needs; `mission.px4_tuning.px4_waypoint_times_s` and `mission.safety.flight_time_s`
for the take-off and transit). Where PX4 is slower than the plan between two sync points no hold
can help: the lag left is reported, and `dronepaint fly` verifies the missions for every timing
within its tolerance and guards them live. Pure functions.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace

import numpy as np

from mission.config import PlanConfig
from mission.model import MissionItem, VehicleMission
from mission.px4_tuning import px4_waypoint_times_s
from mission.safety import flight_time_s
from mission.waypoints import WaypointPlan

NAV_WAYPOINT = 16


def sync_points(wp: WaypointPlan) -> np.ndarray:
    """Waypoint numbers a mission waits at: the first, and each where a lit leg begins."""
    on = np.flatnonzero(wp.leg_light_on & ~np.concatenate([[False], wp.leg_light_on[:-1]]))
    return np.unique(np.concatenate([[0], on])).astype(int)


def _model_times_s(vm: VehicleMission, wp: WaypointPlan, cfg: PlanConfig) -> np.ndarray:
    """(K,) PX4's planned time of each waypoint from the mission start (take-off included)."""
    stroke = px4_waypoint_times_s(wp, None, cfg.acceptance_radius_m)
    phases = flight_time_s(vm.items, vm.home, float(stroke[-1]), cfg.limits, vm.cruise_speed_m_s)
    return phases["takeoff"] + phases["transit"] + stroke


def synchronize_starts(missions: Sequence[VehicleMission], wps: Sequence[WaypointPlan],
                       cfg: PlanConfig) -> tuple[list[VehicleMission], list[WaypointPlan], dict]:
    """Missions and waypoint plans with the sync holds added, and a report {"offset_s",
    "holds_s" per vehicle id, "residual_lag_s" per vehicle id: the largest time by which PX4's
    model is behind the verified plan (+ offset) at a sync point: 0 by construction, kept as a
    check}. A hold never makes a later sync point late: each waits the least slack ahead."""
    plans = [np.asarray(vm.trajectory.t_s)[np.asarray(wp.index)] for vm, wp in zip(
        missions, wps, strict=True)]
    models = [_model_times_s(vm, wp, cfg) for vm, wp in zip(missions, wps, strict=True)]
    offset = max(float(np.max(m[sync_points(wp)] - p[sync_points(wp)]))
                 for m, p, wp in zip(models, plans, wps, strict=True))
    out_m, out_w, report = [], [], {"offset_s": round(offset, 3), "holds_s": {},
                                    "residual_lag_s": {}}
    for vm, wp, t_plan, t_model in zip(missions, wps, plans, models, strict=True):
        extra = np.zeros(len(wp))
        pts = sync_points(wp)
        slack = t_plan[pts] + offset - t_model[pts]    # >= 0 everywhere: offset is the max lead
        for n, k in enumerate(pts):
            # wait as long as no later sync point is made late by it
            extra[k] = max(0.0, float(slack[n:].min()) - extra.sum())
        lag = float(np.max(t_model[pts] + np.cumsum(extra[pts]) - (t_plan[pts] + offset)))
        wp2 = replace(wp, hold_s=wp.hold_s + extra)
        out_m.append(replace(vm, items=_with_holds(vm.items, extra)))
        out_w.append(wp2)
        report["holds_s"][vm.vehicle_id] = [round(float(h), 3) for h in extra if h > 0]
        report["residual_lag_s"][vm.vehicle_id] = round(max(lag, 0.0), 3)
    return out_m, out_w, report


def _with_holds(items: Sequence[MissionItem], extra_s: np.ndarray) -> tuple[MissionItem, ...]:
    """Items with `extra_s[k]` seconds added to the k-th NAV_WAYPOINT's hold (param1)."""
    out, k = [], 0
    for it in items:
        if it.command == NAV_WAYPOINT:
            if extra_s[k] > 0:
                it = replace(it, param1=round(float(it.param1) + float(extra_s[k]), 2))
            k += 1
        out.append(it)
    return tuple(out)

