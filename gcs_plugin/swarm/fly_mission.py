"""Mission mode of `dronepaint fly` (default; survives link loss): the missions verified for
separation, the stroke's PX4 parameters set (`mission.px4_tuning`), upload (verified) with the
geofence, arm, start all at one agreed instant, monitor with a corridor around each planned path
(painting part only) and the live guards. Parameters are restored and the vehicles brought down
by the wrap-up (`fly_wrap_up`).

Separation, before anything is tuned or uploaded (`mission_separation`): the whole flights on
PX4's timing model for every timing within `--timing-tolerance` (`mission.lagged_separation`);
when that cannot be proven (shares of one drawing meeting end to end), the swarm flies in
lockstep (`mission.sync_epochs`): release points cut every lit run into the fewest equal pieces
for which every piece is apart from the others' pieces for any timing, and the ground station
releases the swarm from each release point together (`gcs_plugin.swarm.sync_release`). When
neither is proven: SeparationError (exit 2), nothing uploaded or armed."""

from __future__ import annotations

import math
from dataclasses import replace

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

#: a vehicle counts as at its release point within this distance (m; the lockstep epochs are
#: proven with it): inside a lit run PX4's acceptance radius of the painted waypoints; where the
#: light switches (a lit run's first and last waypoint) it must stand on the point, or its light
#: would come on off the stroke / go off before the stroke's end
RELEASE_RADIUS_M = (0.3, 0.05)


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
    # PX4 times the mission itself: verified before anything is tuned or uploaded
    # (SeparationError, exit 2); in lockstep the missions flown are the ones with release points
    lockstep = mission_separation(vs, names, opts)
    if lockstep is not None:
        for n in names:
            vs[n].plan = replace(vs[n].plan, items=lockstep.missions[n].items)
        swarm.guards["lockstep_proof"] = lockstep.to_json()
    timelines = {n: mission_timeline(vs[n].plan, vs[n].origin, None if opts.tune else {})
                 for n in names}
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
    if lockstep is None:
        await guarded(swarm, vs, names, opts, watch, planned_s=planned, start_unix_s=started)
    else:
        await guarded(swarm, vs, names, opts, watch,
                      lockstep=release_options(lockstep, vs, names))
    return report.ack_spread_s


def mission_separation(vs: dict[str, FlyVehicle], names: list[str], opts: FlyOptions):
    """None when the whole flights are proven apart on PX4's timing within the tolerance (the
    schedule guard holds them to it), else the `LockstepPlan` that proves them apart in lockstep.
    Raises SeparationError (exit 2) when neither is proven."""
    from mission.sync_epochs import plan_lockstep

    if len(names) < 2:
        return None
    timelines = {n: mission_timeline(vs[n].plan, vs[n].origin, None if opts.tune else {})
                 for n in names}
    origins = {n: vs[n].origin for n in names}
    ids = {n: vs[n].plan.vehicle_id for n in names}
    try:
        verify_mission_separation(timelines, origins, ids, opts)
        return None
    except SeparationError as timed:
        first = str(timed)
    try:
        return plan_lockstep({n: vs[n].plan for n in names}, origins, ids,
                             opts.min_separation_m, RELEASE_RADIUS_M)
    except SeparationError as exc:
        raise SeparationError(
            f"on PX4's timing: {first}; in lockstep: {exc}. Mission mode cannot guarantee this "
            f"plan on PX4's own timing: fly it with --mode offboard (the streamed schedule is "
            f"verified as it is flown), or re-plan with more room between the vehicles' "
            f"paths. Nothing was uploaded or armed.") from None


def release_options(lockstep, vs: dict[str, FlyVehicle], names: list[str]) -> dict:
    """The `SyncReleaser` keywords for a `LockstepPlan`: release seqs and points per vehicle."""
    from mission.sync_points import release_points_geodetic

    return {"release_seqs": {n: lockstep.missions[n].release_seqs for n in names},
            "release_points": {n: release_points_geodetic(lockstep.missions[n], vs[n].origin)
                               for n in names},
            "radii_m": lockstep.release_radii_m}


def verify_mission_separation(timelines: dict, origins: dict[str, GeoPoint],
                              vehicle_ids: dict[str, int], opts: FlyOptions) -> dict | None:
    """Mission mode: the whole flights (take-off, transit, stroke, landing) on PX4's timing
    model, in one frame, for every timing within `opts.timing_tolerance_s` of it
    (`mission.lagged_separation`); a vehicle holds where it is before its start and after its
    end. Raises SeparationError."""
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
    rep = check_lagged_separation(paths, opts.min_separation_m, opts.timing_tolerance_s,
                                  vehicle_ids=[vehicle_ids[n] for n in names])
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
