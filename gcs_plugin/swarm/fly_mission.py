"""Mission mode of `dronepaint fly` (default; survives link loss): the missions verified on
PX4's timing for separation, the stroke's PX4 parameters set (`mission.px4_tuning`), upload
(verified) with the geofence, arm, start all at one agreed instant, monitor with a corridor
around each planned path (painting part only) and the live guards. Parameters are restored and
the vehicles brought down by the wrap-up (`fly_wrap_up`)."""

from __future__ import annotations

import math

import numpy as np

from gcs_plugin.swarm.execution import Corridor
from gcs_plugin.swarm.fleet import SwarmController
from gcs_plugin.swarm.fly_options import FlyOptions
from gcs_plugin.swarm.fly_run import FlyVehicle, arm, fail_step, guarded, set_params
from mission.errors import SeparationError
from mission.items import NAV_WAYPOINT
from mission.mission_paths import waypoint_plan_from_items
from mission.mission_timeline import mission_timeline
from mission.model import GeoPoint


async def tune(v: FlyVehicle, opts: FlyOptions) -> None:
    """Set the stroke's PX4 parameters (mission mode)."""
    from mission.px4_tuning import px4_params_for

    wp = waypoint_plan_from_items(v.plan.items, v.origin, v.origin, v.plan.cruise_speed_m_s)
    params = px4_params_for(wp)
    await set_params(v, opts, params)
    v.stroke_params = params


async def fly_mission(swarm: SwarmController, vs: dict[str, FlyVehicle], opts: FlyOptions,
                      on_update) -> float:
    """Tune, upload, arm, start together, monitor. Parameters are restored and the vehicles
    brought down by fly_swarm's wrap-up (`fly_wrap_up`), on every exit path."""
    names = [n for n, v in vs.items() if v.ok]
    timelines = {n: mission_timeline(vs[n].plan, vs[n].origin, None if opts.tune else {})
                 for n in names}
    # PX4 times the mission itself: verified for every timing within the tolerance, before
    # anything is tuned or uploaded (SeparationError, exit 2)
    verify_mission_separation(timelines, {n: vs[n].origin for n in names},
                              {n: vs[n].plan.vehicle_id for n in names}, opts)
    if opts.tune and names:
        for name, res in (await swarm.each(lambda link: tune(vs[link.name], opts),
                                           names)).items():
            fail_step(vs[name], "set PX4 parameters", res)
        names = [n for n in names if vs[n].ok]
    missions = {n: vs[n].plan.items for n in names}
    for name, res in (await swarm.upload_all(missions)).items():
        fail_step(vs[name], "upload_mission", res)
    fences = {n: vs[n].plan.fence_items for n in names if vs[n].ok and vs[n].plan.fence_items}
    if fences:
        for name, res in (await swarm.upload_geofence_all(fences)).items():
            fail_step(vs[name], "upload_geofence", res)
    names = [n for n in names if vs[n].ok]
    names = await arm(swarm, vs, names)
    if not names:
        return math.nan
    report = await swarm.start_all(names, lead_s=opts.start_lead_s)
    for name, res in report.results.items():
        fail_step(vs[name], "start_mission", res)
    names = [n for n in names if vs[n].ok]
    corridors = {n: painting_only(swarm, n, vs[n], Corridor(vs[n].path_enu_m,
                                                              opts.corridor_m))
                 for n in names if vs[n].path_enu_m is not None and len(vs[n].path_enu_m)}
    started = report.at_unix_s          # the agreed start instant of every mission
    watch = swarm.monitor(names, timeout_s=opts.timeout_s, corridors=corridors,
                          on_update=(lambda tr: on_update(tr.vehicle, tr)) if on_update else None,
                          **battery_watch(opts))
    planned = {n: timelines[n].waypoint_times_s for n in names}
    await guarded(swarm, vs, names, opts, watch, planned_s=planned, start_unix_s=started)
    return report.ack_spread_s


def verify_mission_separation(timelines: dict, origins: dict[str, GeoPoint],
                              vehicle_ids: dict[str, int], opts: FlyOptions) -> dict | None:
    """Mission mode: the whole flights (take-off, transit, stroke, landing) on PX4's timing
    model, in one frame, for every timing within `opts.timing_tolerance_s` of it
    (`mission.lagged_separation`); a vehicle holds where it is before its start and after its
    end. Raises SeparationError (exit 2) before anything is uploaded."""
    from mission.geo import enu_to_geodetic, geodetic_to_enu
    from mission.lagged_separation import check_lagged_separation

    if len(timelines) < 2:
        return None
    names = list(timelines)
    ref = origins[names[0]]
    t_end = max(float(timelines[n].t_s[-1]) for n in names)
    paths = []
    for n in names:
        tl = timelines[n]
        lat, lon, alt = enu_to_geodetic(tl.pos_enu_m, origins[n])
        pos = geodetic_to_enu(lat, lon, alt, ref)
        t, p = np.append(tl.t_s, t_end + 1.0), np.vstack([pos, pos[-1:]])
        paths.append((t, p))
    try:
        rep = check_lagged_separation(paths, opts.min_separation_m, opts.timing_tolerance_s,
                                      vehicle_ids=[vehicle_ids[n] for n in names])
    except SeparationError as exc:
        raise SeparationError(
            f"{exc}. Mission mode cannot guarantee this plan on PX4's own timing: fly it with "
            f"--mode offboard (the streamed schedule is verified as it is flown), or re-plan "
            f"with more room between the vehicles' paths. Nothing was uploaded or armed."
        ) from None
    return {"min_separation_m": rep.min_separation_m, "lag_s": rep.lag_s}


def battery_watch(opts: FlyOptions) -> dict:
    """swarm.monitor's mid-flight battery options from FlyOptions."""
    if opts.low_battery is None or opts.battery_reserve_frac <= 0:
        return {}
    return {"battery_floor_frac": opts.battery_reserve_frac,
            "low_battery_verb": opts.low_battery}


def painting_only(swarm: SwarmController, name: str, v: FlyVehicle, corridor: Corridor):
    """The corridor check, active from the first waypoint reached to the last one (the climb
    from the ground and the final descent are not on the painted path)."""
    wp = [it.seq for it in v.plan.items if it.command == NAV_WAYPOINT]
    first, last = wp[0], wp[-1]

    def check(sample):
        tr = swarm.tracks.get(name)
        pr = tr.progress if tr is not None else None
        if pr is None or not (first < pr.current <= last):
            return None
        return corridor.check(sample)

    return check
