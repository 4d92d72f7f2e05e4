"""Offboard mode of `dronepaint fly` (most precise; needs the link): each vehicle's feasible
setpoint schedule (`mission.setpoints`) built from the plan's verified trajectory, verified for
separation as it will be streamed, PX4's offboard-loss action set, arm, take off to the first
point's altitude, transit to the first point, then every schedule streamed from one agreed
instant with the corridor watched by the streamer (`swarm.execution.OffboardStreamer`) and the
live guards beside it; hold at the end. The wrap-up (`fly_wrap_up`) lands and restores."""

from __future__ import annotations

import asyncio

import numpy as np

from gcs_plugin.errors import LinkError
from gcs_plugin.links.base import VehicleLink
from gcs_plugin.swarm.execution import Corridor, OffboardStreamer, Schedule
from gcs_plugin.swarm.fleet import FlightState, SwarmController, VehicleTrack
from gcs_plugin.swarm.fly_options import FlyOptions, VehiclePlan
from gcs_plugin.swarm.fly_run import FlyVehicle, arm, fail_step, guarded, set_params
from mission.mission_paths import trajectory_from_path, waypoint_plan_from_items
from mission.model import GeoPoint, Trajectory
from mission.px4_tuning import PAINT_XY_P

#: offboard: what PX4 does when the setpoint stream stops. Its default (0, position mode)
#: needs RC; without RC this PX4 falls back to return-home, flying straight home across the
#: formation (measured on PX4 SITL, tests/px4/test_px4_faults.py). 5 = hold where it is: the
#: held positions are on the verified trajectories; after 0.5 s without setpoints (PX4's
#: default COM_OF_LOSS_T 1 s let it drift 1.4 m at 1 m/s on PX4 SITL). Set before arming,
#: restored after.
OFFBOARD_LOSS_PARAMS = {"COM_OBL_RC_ACT": 5.0, "COM_OF_LOSS_T": 0.5}
#: offboard painting (unless --no-tune): the horizontal position gain mission mode paints with
#: (mission.px4_tuning.PAINT_XY_P), so PX4 takes back the few cm a corner or a late setpoint
#: costs within a second instead of several. Measured on PX4 SITL (the px4 tier's 5 m square,
#: drag lead 0.5 s, PX4's estimate): MPC_XY_P 0.95 2.5/6.2, 2.5/6.2, 3.9/12.2 cm mean/max;
#: 1.8 1.7/8.5, 2.1/6.2, 2.7/8.0, 2.0/5.3 cm.
OFFBOARD_TUNING = {"MPC_XY_P": PAINT_XY_P}


async def fly_offboard(swarm: SwarmController, vs: dict[str, FlyVehicle], opts: FlyOptions,
                       clock) -> float:
    """Schedules, verified; offboard-loss action, arm, take off, then transit and stream under
    the live guards. Returns the spread of the stream starts."""
    names = [n for n, v in vs.items() if v.ok and v.path_enu_m is not None and len(v.path_enu_m)]
    schedules, offsets = offboard_schedules(vs, names, opts)
    # What will be streamed is what is verified: the re-timed schedules, each from its offset.
    verify_streamed_separation({n: (vs[n].origin, schedules[n], offsets[n]) for n in names},
                               {n: vs[n].plan.vehicle_id for n in names}, opts.min_separation_m)
    params = {**OFFBOARD_LOSS_PARAMS, **(OFFBOARD_TUNING if opts.tune else {})}
    for name, res in (await swarm.each(
            lambda link: set_params(vs[link.name], opts, params), names)).items():
        fail_step(vs[name], "set PX4 offboard-loss action", res)
    names = [n for n in names if vs[n].ok]
    names = await arm(swarm, vs, names)
    names = await _take_off(swarm, vs, names, schedules)

    stop = asyncio.Event()
    return await guarded(swarm, vs, names, opts,
                         _offboard_paint(swarm, vs, names, opts, schedules, offsets, clock, stop),
                         stop=stop)


def offboard_schedules(vs: dict[str, FlyVehicle], names: list[str], opts: FlyOptions
                       ) -> tuple[dict[str, Schedule], dict[str, float]]:
    """Each named vehicle's setpoint schedule and its start offset (s, the earliest at 0); the
    schedule's duration and positions are recorded on the vehicle."""
    from mission.setpoints import offboard_setpoints

    schedules: dict[str, Schedule] = {}
    offsets: dict[str, float] = {}
    for n in names:
        v = vs[n]
        traj, offsets[n] = offboard_trajectory(v.plan, v.origin)
        # the plan's verified trajectory is streamed on its own (feasible, acceleration-limited)
        # time law: the swarm was verified at those times; rebuilt from items it has no timing
        # of its own and is flown rest to rest
        profile = "curvature" if v.plan.trajectory is not None else "rest_to_rest"
        schedules[n] = Schedule.of(offboard_setpoints(
            traj, rate_hz=opts.offboard_rate_hz, profile=profile,
            max_acc_m_s2=opts.offboard_max_acc_m_s2, drag_coeff=opts.drag_coeff))
        v.schedule_s = float(schedules[n].t_s[-1] - schedules[n].t_s[0])
        v.streamed_path_enu_m = schedules[n].pos_enu_m
    base = min(offsets.values(), default=0.0)
    return schedules, {n: o - base for n, o in offsets.items()}


async def _take_off(swarm: SwarmController, vs: dict[str, FlyVehicle], names: list[str],
                    schedules: dict[str, Schedule]) -> list[str]:
    """Take each vehicle off to its first setpoint's altitude; the names still ok after it."""

    async def takeoff(link: VehicleLink) -> None:
        v = vs[link.name]
        first_up = float(schedules[link.name].pos_enu_m[0][2])
        home = await link.home()
        alt_rel = first_up + (v.origin.alt_amsl_m - home.alt_amsl_m)
        await link.takeoff(max(alt_rel, 1.0))
        # PX4 SITL under load sometimes climbs to its 2.5 m default although MIS_TAKEOFF_ALT
        # read back right (px4.log "Using default takeoff altitude"): once the vehicle has
        # levelled off in the air (< 5 cm in 2 s), the offboard transit climbs the rest
        level: list[tuple[float, float]] = []
        try:
            async with asyncio.timeout(60.0):
                async for p in link.positions():
                    if p.alt_rel_home_m is None:
                        continue
                    if p.alt_rel_home_m > 0.9 * alt_rel:
                        break
                    level = [s for s in level if s[0] >= p.t_s - 2.0] + [(p.t_s, p.alt_rel_home_m)]
                    alts = [a for _, a in level]
                    if (p.alt_rel_home_m > 1.0 and level[-1][0] - level[0][0] >= 1.9
                            and max(alts) - min(alts) < 0.05):
                        break
        except TimeoutError:
            raise LinkError(link.name, "takeoff", f"did not reach {alt_rel:.1f} m") from None

    for name, res in (await swarm.each(takeoff, names)).items():
        fail_step(vs[name], "takeoff", res)
    return [n for n in names if vs[n].ok]


async def _offboard_paint(swarm: SwarmController, vs: dict[str, FlyVehicle], names: list[str],
                          opts: FlyOptions, schedules: dict[str, Schedule],
                          offsets: dict[str, float], clock, stop: asyncio.Event) -> float:
    """Transit to the first points, then stream every schedule from one agreed instant (each
    from its offset); `stop` (a live guard tripped) ends every stream with the vehicle held.
    Returns the spread of the stream starts."""

    async def transit(link: VehicleLink) -> None:
        """Fly from where the take-off ended to the first point (rest to rest, in OFFBOARD)."""
        here = await anext(link.positions())
        start = np.asarray(here.pos_enu_m, dtype=float)
        first = np.asarray(schedules[link.name].pos_enu_m[0], dtype=float)
        if np.linalg.norm(first - start) < 0.1:
            return
        sched = transit_schedule(start, first, opts)
        await OffboardStreamer(link, rate_hz=opts.offboard_rate_hz, clock=clock,
                               stop=stop).fly(sched, hold_at_end=False)

    for name, res in (await swarm.each(transit, names)).items():
        fail_step(vs[name], "offboard transit", res)
    names = [n for n in names if vs[n].ok]
    at = clock() + opts.start_lead_s + 1.0  # after the pre-stream

    async def stream(link: VehicleLink) -> None:
        v = vs[link.name]
        streamer = OffboardStreamer(link, rate_hz=opts.offboard_rate_hz,
                                    corridor=Corridor(v.streamed_path_enu_m, opts.corridor_m),
                                    clock=clock, stop=stop)
        tr = swarm.tracks.setdefault(link.name, VehicleTrack(link.name))
        tr.state = FlightState.FLYING
        try:
            rep = await streamer.fly(schedules[link.name],
                                     start_at_unix_s=at + offsets[link.name])
        except LinkError as exc:
            # one stream stopped (its vehicle is held): the others would fly on out of step
            # with it, off the timing they were verified on: hold the whole swarm
            if not stop.is_set() and len(names) > 1:
                stop.set()
                await swarm.hold_everyone(names, f"vehicle {v.plan.vehicle_id}'s stream "
                                                 f"stopped: {exc.detail}")
            raise
        v.stream_start_s, v.stream_end_s = rep.started_unix_s, rep.finished_unix_s
        v.light_commands = [{"t_unix_s": round(t, 3), "on": on, "error": err or None}
                            for t, on, err in rep.light_commands]
        tr.state, tr.started_s, tr.finished_s = FlightState.FINISHED, rep.started_unix_s, \
            rep.finished_unix_s

    for name, res in (await swarm.each(stream, names)).items():
        fail_step(vs[name], "offboard", res)
        if not res.ok:
            tr = swarm.tracks.setdefault(name, VehicleTrack(name))
            held = tr.state is FlightState.HELD
            tr.state = FlightState.HELD if held else FlightState.CORRIDOR \
                if "corridor" in (res.error or "") else FlightState.FAILED
            tr.reason = tr.reason if held else res.error or ""
    starts = [vs[n].stream_start_s for n in names if vs[n].stream_start_s is not None]
    return (max(starts) - min(starts)) if len(starts) >= 2 else 0.0


def transit_schedule(start_enu_m, first_enu_m, opts: FlyOptions) -> Schedule:
    """Offboard: the rest-to-rest move from where the take-off ended to the stroke's first point,
    with the same rate, acceleration limit and drag feed-forward as the stroke."""
    from mission.setpoints import offboard_setpoints

    traj = trajectory_from_path(np.vstack([np.asarray(start_enu_m, dtype=float),
                                           np.asarray(first_enu_m, dtype=float)]),
                                opts.transit_speed_m_s)
    return Schedule.of(offboard_setpoints(traj, rate_hz=opts.offboard_rate_hz,
                                          max_acc_m_s2=opts.offboard_max_acc_m_s2,
                                          drag_coeff=opts.drag_coeff), with_light=False)


def offboard_trajectory(plan: VehiclePlan, origin: GeoPoint) -> tuple[Trajectory, float]:
    """What offboard flies for `plan`, ENU from `origin` (the vehicle's home), and its start
    on the plan's common clock (s): the plan's verified trajectory (vehicle_<id>.trajectory.csv,
    moved from the plan origin's frame through WGS84) with its pen-up legs and light, else the
    mission's waypoints with the light of their items (`mission.items.light_of_item`)."""
    from mission.geo import enu_to_geodetic, geodetic_to_enu

    tr = plan.trajectory
    if tr is not None and plan.plan_origin is not None:
        lat, lon, alt = enu_to_geodetic(tr.pos_enu_m, plan.plan_origin)
        return Trajectory(t_s=tr.t_s - tr.t_s[0], pos_enu_m=geodetic_to_enu(lat, lon, alt, origin),
                          light_on=tr.light_on, color_rgb=tr.color_rgb), float(tr.t_s[0])
    wp = waypoint_plan_from_items(plan.items, origin, origin, plan.cruise_speed_m_s, plan.light)
    traj = trajectory_from_path(wp.pos_enu_m, plan.cruise_speed_m_s)
    legs = np.asarray(wp.leg_light_on, dtype=bool)
    if len(traj) == len(legs) + 1:   # sample k ends leg k-1; the first takes the first leg's
        traj = Trajectory(t_s=traj.t_s, pos_enu_m=traj.pos_enu_m,
                          light_on=np.concatenate([legs[:1], legs]))
    return traj, 0.0


def verify_streamed_separation(streams: dict[str, tuple[GeoPoint, Schedule, float]],
                               vehicle_ids: dict[str, int], min_separation_m: float) -> None:
    """The minimum separation on the schedules offboard will stream (name → (the vehicle's ENU
    origin, its schedule, its start offset s)), in one frame; SeparationError (exit 2, nothing
    armed) names the pair and the time. Before and after its schedule a vehicle holds at its
    first / last setpoint, as the streamer does."""
    from mission.geo import enu_to_geodetic, geodetic_to_enu
    from mission.separation import check_separation

    if len(streams) < 2:
        return
    ref = next(iter(streams.values()))[0]
    trajs = []
    for origin, sched, offset in streams.values():
        lat, lon, alt = enu_to_geodetic(sched.pos_enu_m, origin)
        trajs.append(Trajectory(t_s=sched.t_s - sched.t_s[0] + offset,
                                pos_enu_m=geodetic_to_enu(lat, lon, alt, ref),
                                light_on=np.zeros(len(sched.t_s), dtype=bool)))
    check_separation(trajs, min_separation_m, vehicle_ids=[vehicle_ids[n] for n in streams])
