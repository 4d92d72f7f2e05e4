"""One flight of the swarm from planned missions to a summary: what `dronepaint fly` runs.

Mission mode (default; survives link loss): set the PX4 parameters the stroke needs
(`mission.px4_tuning`), upload (verified), arm, start all at one agreed instant, monitor with a
corridor around each planned path, optionally land, restore the parameters.

Offboard mode (most precise; needs the link): arm, take off to the first point's altitude, then
stream each vehicle's feasible setpoint schedule (`mission.setpoints`) from one agreed instant,
with the corridor watched by the streamer, hold at the end, optionally land.

A vehicle that fails a step is left out of the following steps and reported with the reason;
the others go on. Telemetry of every vehicle is recorded from connect to the end.

Time vs plan (fly_summary.json, per vehicle): `planned_duration_s` is the honest plan — in
mission mode PX4's time with the stroke's parameters (`mission.px4_tuning.px4_stroke_time_s`:
stops at corners, waypoint speed caps, holds), offboard the streamed schedule's length;
`nominal_duration_s` is length / commanded speed; `time_vs_plan` = painted / planned;
`behind_schedule_max_s` compares each waypoint's reach time with PX4's planned one.
"""

from __future__ import annotations

import asyncio
import contextlib
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from gcs_plugin import flight_defaults
from gcs_plugin.errors import DRONEPAINT_ERRORS, BatteryRefused, LinkError, UsageError
from gcs_plugin.links.base import VehicleLink
from gcs_plugin.swarm.end_action import (
    EndAction,
    EndReport,
    airborne,
    latest_status,
    run_detached,
    secure_airborne,
)
from gcs_plugin.swarm.execution import (
    Corridor,
    OffboardStreamer,
    Schedule,
    apply_params,
    restore_params,
)
from gcs_plugin.swarm.fleet import DropoutPolicy, FlightState, SwarmController, VehicleTrack
from gcs_plugin.swarm.flight_record import FlightRecorder, deviation_stats
from gcs_plugin.swarm.fly_summary import write_json_atomic
from mission.config import LightConfig
from mission.errors import SeparationError
from mission.mission_paths import (
    acceptance_radius_m,
    path_from_items,
    trajectory_from_path,
    waypoint_plan_from_items,
)
from mission.mission_timeline import mission_timeline
from mission.model import GeoPoint, MissionItem, Trajectory
from mission.px4_tuning import px4_waypoint_times_s

NAV_WAYPOINT = 16


@dataclass(frozen=True)
class VehiclePlan:
    """What one vehicle should fly, as read from `vehicle_<id>.plan`."""

    vehicle_id: int
    items: tuple[MissionItem, ...]
    home: GeoPoint | None
    cruise_speed_m_s: float
    fence_items: tuple[MissionItem, ...] = ()
    # how the plan switches the light (summary.json config.light; PX4's actuator set default)
    light: LightConfig = field(default_factory=LightConfig)
    # the verified timed trajectory (vehicle_<id>.trajectory.csv), ENU metres from
    # `plan_origin` (the plan's --origin, the same frame for every vehicle); None: not written
    trajectory: Trajectory | None = None
    plan_origin: GeoPoint | None = None


@dataclass(frozen=True)
class FlyOptions:
    mode: str = "mission"                 # "mission" | "offboard"
    land_at_end: bool = False
    policy: DropoutPolicy = DropoutPolicy.HOLD_ALL
    corridor_m: float = flight_defaults.CORRIDOR_M    # ≤ (separation − buffer) / 2
    timeout_s: float = 600.0
    start_lead_s: float = 0.5             # arm, then start this long after (all together)
    connect_timeout_s: float = 30.0
    ready_timeout_s: float = 60.0
    tune: bool = True                     # mission mode: set/restore PX4 params
    offboard_rate_hz: float = 20.0
    offboard_max_acc_m_s2: float = 2.0
    transit_speed_m_s: float = 1.0        # offboard: take-off point -> first point
    # offboard: acc feed-forward += drag_coeff * vel (1/s), stroke and transit alike. 1.0 suits
    # SIH-like quadrotors (the sim leaves ~14 cm mean without it); set 0 for other airframes.
    drag_coeff: float = flight_defaults.DRAG_PER_S
    dropout_after_s: float = 3.0
    # Battery margin before arming (`mission.safety.check_battery`): a vehicle whose reported
    # charge cannot cover the planned flight plus the reserve is refused. endurance_s None = off.
    endurance_s: float | None = 900.0
    battery_reserve_frac: float = 0.25
    battery_timeout_s: float = 10.0       # wait this long for the first battery report
    # The end of every flight (gcs_plugin.swarm.end_action): the vehicles still in the air are held,
    # then after abort_hold_s landed / returned (on_abort; land_at_end on a normal end lands
    # at once); wait at most land_wait_s for them to be on the ground.
    on_abort: EndAction = EndAction.LAND
    abort_hold_s: float = 10.0
    land_wait_s: float = 180.0
    # Mid-flight: a charge below battery_reserve_frac sends that vehicle home ("return") or
    # down ("land"); the others follow `policy`. None: not watched.
    low_battery: str | None = "return"
    # Where each vehicle's own PX4 parameters are saved before tuning (preflight.param_store);
    # None: not saved to a file (kept in memory only).
    params_dir: Path | None = None
    summary_every_s: float = 2.0          # fly_summary.json rewritten this often during flight
    # separation: the streamed schedules (offboard) / the missions on PX4's timing within
    # timing_tolerance_s (mission) are verified against min_separation_m (the plan's summary.json
    # min_separation_limit_m) before arming; live, the guards hold every vehicle when a pair
    # closes below min_separation_m - separation_buffer_m or a mission drifts off its timing by
    # more than timing_tolerance_s (gcs_plugin.flight_defaults, gcs_plugin.swarm.separation_guard)
    min_separation_m: float = flight_defaults.MIN_SEPARATION_M
    separation_buffer_m: float = flight_defaults.SEPARATION_BUFFER_M
    timing_tolerance_s: float = flight_defaults.TIMING_TOLERANCE_S
    guard_rate_hz: float = flight_defaults.GUARD_RATE_HZ
    # GPS fix (gcs_plugin.rtk.fix): before anything is tuned or armed every vehicle must report
    # require_fix ("rtk-fixed" | "rtk-float" | "3d"; None: not checked) within fix_wait_s, else
    # FixTooLow (exit 2); live, a vehicle below it for fix_grace_s holds the swarm
    require_fix: str | None = flight_defaults.REQUIRE_FIX
    fix_wait_s: float = flight_defaults.FIX_WAIT_S
    fix_grace_s: float = 0.5


class VehicleAirborne(UsageError):
    """A vehicle is already in the air (e.g. still flying the mission of an earlier run): fly
    refuses to upload and restart it from item 0 (exit 2, nothing sent)."""


@dataclass
class _Vehicle:
    plan: VehiclePlan
    link: VehicleLink
    origin: GeoPoint | None = None
    path_enu_m: np.ndarray | None = None
    recorder: FlightRecorder | None = None
    error: str = ""
    failed_step: str = ""
    previous_params: dict[str, float] = field(default_factory=dict)
    stream_start_s: float | None = None
    stream_end_s: float | None = None
    # the PX4 parameters the stroke flies with ({} = PX4's defaults), for the planned time
    stroke_params: dict[str, float] = field(default_factory=dict)
    schedule_s: float | None = None       # offboard: the streamed schedule's duration
    battery: dict | None = None           # the pre-arm battery check (fly_summary.json)
    armed_by_us: bool = False             # an arm command was sent: ours to bring down
    params_file: Path | None = None       # gcs_plugin.preflight.param_store file of its own values
    params_restored_from_file: dict[str, float] = field(default_factory=dict)
    params_restored: bool | None = None   # None: not tuned
    end: EndReport | None = None
    light_output: dict | None = None      # gcs_plugin.preflight.lights.ensure_light_output's record
    streamed_path_enu_m: np.ndarray | None = None  # offboard: the positions streamed
    light_commands: list | None = None    # offboard: every light command sent (t, on, error)

    @property
    def ok(self) -> bool:
        return not self.error


def _fail(v: _Vehicle, step: str, res) -> None:
    if not res.ok and not v.error:
        v.error, v.failed_step = res.error or "failed", step


@dataclass
class _Run:
    """One fly_swarm call: the vehicles, the swarm, what happened so far (for the summary)."""

    vs: dict[str, _Vehicle]
    swarm: SwarmController
    opts: FlyOptions
    clock: Callable[[], float]
    log_dir: Path | None
    t_begin: float
    start_spread_s: float = math.nan
    aborted: str | None = None
    rec_tasks: list[asyncio.Task] = field(default_factory=list)
    cleanup_errors: list[str] = field(default_factory=list)
    extras: Callable[[], dict] | None = None     # more summary entries (e.g. "rtk")
    gps_fix: dict | None = None                  # the pre-flight fix check

    def summary(self, complete: bool) -> dict:
        out = _summary(self.swarm, self.vs, self.opts, self.start_spread_s,
                       self.clock() - self.t_begin)
        out.update(complete=complete, aborted=self.aborted, on_abort=self.opts.on_abort.value,
                   land_at_end=self.opts.land_at_end, cleanup_errors=list(self.cleanup_errors),
                   guards=dict(self.swarm.guards), min_separation_m=self.opts.min_separation_m,
                   separation_buffer_m=self.opts.separation_buffer_m,
                   timing_tolerance_s=self.opts.timing_tolerance_s, gps_fix=self.gps_fix)
        if self.extras is not None:
            out.update(self.extras())
        return out

    def write_summary(self, complete: bool) -> dict:
        out = self.summary(complete)
        if self.log_dir is not None:
            write_json_atomic(Path(self.log_dir) / "fly_summary.json", out)
        return out

    async def write_periodically(self) -> None:
        """Rewrite fly_summary.json during the flight on a worker thread: the summary's
        deviation statistics cost tens of milliseconds per vehicle, and the event loop also
        streams the offboard setpoints (it fell 0.25 s behind with 8 vehicles)."""
        while True:
            await asyncio.sleep(self.opts.summary_every_s)
            await asyncio.to_thread(self.write_summary, False)


async def fly_swarm(
    pairs: Sequence[tuple[VehiclePlan, VehicleLink]],
    opts: FlyOptions = FlyOptions(),
    *,
    log_dir: Path | None = None,
    on_update: Callable[[str, VehicleTrack], None] | None = None,
    clock: Callable[[], float] = time.time,
    extras: Callable[[], dict] | None = None,
) -> dict:
    """Fly every (plan, link) pair; return the summary (also written to log_dir, and rewritten
    there every `opts.summary_every_s` during the flight; flight_<id>.csv streamed as it flies).

    Whatever ends the flight — the normal end, failed or dropped vehicles, an exception, a
    cancellation (SIGINT/SIGTERM in `dronepaint fly`) — every vehicle this run armed that is
    still in the air gets the end action (`swarm.end_action`), the parameters are restored,
    the records closed and the summary written (`complete: true`, `aborted`: why, or null)."""
    if opts.mode not in ("mission", "offboard"):
        raise ValueError(f"mode must be 'mission' or 'offboard', not {opts.mode!r}")
    vs = {link.name: _Vehicle(plan, link) for plan, link in pairs}
    swarm = SwarmController([v.link for v in vs.values()], policy=opts.policy,
                            dropout_after_s=opts.dropout_after_s, clock=clock)
    run = _Run(vs, swarm, opts, clock, Path(log_dir) if log_dir is not None else None, clock(),
               extras=extras)
    writer = asyncio.create_task(run.write_periodically()) if log_dir is not None else None
    try:
        await _connect_and_fly(run, on_update)
    except asyncio.CancelledError:
        run.aborted = "interrupted (cancelled, e.g. SIGINT/SIGTERM)"
        raise
    except BaseException as exc:
        run.aborted = f"{type(exc).__name__}: {exc}"
        raise
    finally:
        await run_detached(_wrap_up(run, writer))
    return run.summary(complete=True)


async def _connect_and_fly(run: _Run, on_update) -> None:
    vs, swarm, opts = run.vs, run.swarm, run.opts
    for name, res in (await swarm.connect_all(opts.connect_timeout_s)).items():
        _fail(vs[name], "connect", res)
    names = [n for n, v in vs.items() if v.ok]
    for name, res in (await swarm.wait_ready_all(opts.ready_timeout_s, names)).items():
        _fail(vs[name], "wait_ready", res)
    for v in vs.values():
        if not v.ok:
            continue
        v.origin = v.plan.home or await v.link.home()
        if hasattr(v.link, "enu_origin"):
            v.link.enu_origin = v.origin
        v.path_enu_m = path_from_items(list(v.plan.items), v.origin, v.origin)
        csv_path = run.log_dir / f"flight_{v.plan.vehicle_id}.csv" if run.log_dir else None
        v.recorder = FlightRecorder(v.link, csv_path)
        run.rec_tasks.append(asyncio.create_task(v.recorder.run()))
    await _refuse_airborne(vs)
    await _check_fix(run)
    names = [n for n, v in vs.items() if v.ok]
    for name, res in (await swarm.each(lambda link: _light_output(vs[link.name]),
                                       names)).items():
        _fail(vs[name], "light output", res)
    if opts.endurance_s is not None:
        names = [n for n, v in vs.items() if v.ok]
        for name, res in (await swarm.each(lambda link: _check_battery(vs[link.name], opts),
                                           names)).items():
            _fail(vs[name], "battery check", res)
    if opts.mode == "mission":
        run.start_spread_s = await _fly_mission(swarm, vs, opts, on_update)
    else:
        run.start_spread_s = await _fly_offboard(swarm, vs, opts, run.clock)


async def _check_fix(run: _Run) -> None:
    """Before anything is set or armed: every vehicle reports the GPS fix the show needs
    (gcs_plugin.rtk.fix.require_fix; FixTooLow, exit 2, names the vehicles below it)."""
    from gcs_plugin.rtk.fix import require_fix

    if run.opts.require_fix is None:
        return
    ok = [v for v in run.vs.values() if v.ok]
    ids = {v.link.name: v.plan.vehicle_id for v in ok}
    run.gps_fix = {"require_fix": run.opts.require_fix, "wait_s": run.opts.fix_wait_s}
    fixes = await require_fix([v.link for v in ok], run.opts.require_fix, run.opts.fix_wait_s,
                              ids)
    run.gps_fix["fix_type"] = {str(ids[n]): f for n, f in fixes.items()}


async def _light_output(v: _Vehicle) -> None:
    """Before arming: the light output drives "Peripheral via Actuator Set" (preflight.lights)."""
    from gcs_plugin.preflight.lights import ensure_light_output

    v.light_output = await ensure_light_output(v.link, v.plan.light)


async def _refuse_airborne(vs: dict[str, _Vehicle]) -> None:
    """A vehicle already in the air (armed and in air, e.g. flying an earlier run's mission) is
    never re-uploaded and restarted from item 0: VehicleAirborne (exit 2) naming it."""
    flying = []
    for v in vs.values():
        if not v.ok:
            continue
        st = await latest_status(v.link)
        if airborne(st):
            flying.append(f"vehicle {v.plan.vehicle_id} ({v.link.name}) is already in the air "
                          f"({st.flight_mode})")
    if flying:
        raise VehicleAirborne("; ".join(flying) + ": refusing to upload and restart its mission "
                              "from item 0 (no --restart: let it finish or land it first)")


async def _wrap_up(run: _Run, writer: asyncio.Task | None) -> None:
    """Every exit path: end action for the vehicles still in the air, parameters restored,
    records closed, links closed, the final summary. A failed step is recorded, never skips
    the next one."""
    vs, opts = run.vs, run.opts
    mine = [v.link for v in vs.values() if v.armed_by_us]
    clean = run.aborted is None
    action = EndAction.LAND if (opts.land_at_end and clean) else opts.on_abort
    if mine:
        ends = await secure_airborne(mine, action, hold_s=opts.abort_hold_s,
                                     immediate=opts.land_at_end and clean,
                                     wait_s=opts.land_wait_s, clock=run.clock)
        for name, rep in ends.items():
            vs[name].end = rep
    for v in vs.values():
        if v.params_restored is False:
            await _restore(v, run)
    for t in run.rec_tasks:
        t.cancel()
    for t in run.rec_tasks:
        with contextlib.suppress(asyncio.CancelledError, *DRONEPAINT_ERRORS):
            await t
    if writer is not None:
        writer.cancel()
        with contextlib.suppress(asyncio.CancelledError):
            await writer
    try:
        await run.swarm.close_all()
    except DRONEPAINT_ERRORS as exc:
        run.cleanup_errors.append(f"close: {exc}")
    run.write_summary(complete=True)


async def _restore(v: _Vehicle, run: _Run) -> None:
    """The vehicle's own parameter values back; its saved file removed once they are."""
    from gcs_plugin.preflight.param_store import forget_saved

    try:
        await restore_params(v.link, v.previous_params)
    except LinkError as exc:
        run.cleanup_errors.append(f"restore parameters of {v.link.name}: {exc}"
                                  + (f" (saved in {v.params_file})" if v.params_file else ""))
        return
    v.params_restored = True
    if v.params_file is not None:
        forget_saved(v.params_file)


async def _check_battery(v: _Vehicle, opts: FlyOptions) -> None:
    """Before arming: the first battery report against the planned flight time (take-off,
    transit, PX4's stroke time, landing / RTL: `mission.safety.flight_time_s`). Raises
    BatteryRefused (the vehicle is left out, the others fly). A report without a charge
    (voltage only) is recorded and let through; no report within the timeout refuses
    (`gcs_plugin.preflight.battery`, shared with the live loop)."""
    from gcs_plugin.preflight.battery import battery_verdict, first_battery_sample
    from mission.config import SafetyLimits
    from mission.errors import SafetyError
    from mission.px4_tuning import px4_stroke_time_s
    from mission.safety import flight_time_s

    link = v.link
    sample = await first_battery_sample(link, opts.battery_timeout_s)
    timing = _stroke_timing(v)
    painting_s = 0.0
    if timing is not None:
        wp, _, radius = timing
        painting_s = px4_stroke_time_s(wp, None if opts.tune else {}, radius)
    limits = SafetyLimits(endurance_s=opts.endurance_s,
                          battery_reserve_frac=opts.battery_reserve_frac)
    try:
        phases = flight_time_s(v.plan.items, v.origin, painting_s, limits,
                               v.plan.cruise_speed_m_s)
    except SafetyError as exc:  # a virtual DronePaintError: re-raise as a real one
        raise BatteryRefused(link.name, "battery check", str(exc)) from exc
    try:
        v.battery = battery_verdict(link.name, v.plan.vehicle_id, sample, phases, limits)
    except BatteryRefused as exc:
        v.battery = exc.record
        raise


#: offboard: what PX4 does when the setpoint stream stops. Its default (0, position mode)
#: needs RC; without RC this PX4 falls back to return-home, flying straight home across the
#: formation (measured on PX4 SITL, tests/px4/test_px4_faults.py). 5 = hold where it is: the
#: held positions are on the verified trajectories; after 0.5 s without setpoints (PX4's
#: default COM_OF_LOSS_T 1 s let it drift 1.4 m at 1 m/s on PX4 SITL). Set before arming,
#: restored after.
OFFBOARD_LOSS_PARAMS = {"COM_OBL_RC_ACT": 5.0, "COM_OF_LOSS_T": 0.5}


async def _tune(v: _Vehicle, opts: FlyOptions) -> None:
    """Set the stroke's PX4 parameters (mission mode)."""
    from mission.px4_tuning import px4_params_for

    wp = waypoint_plan_from_items(v.plan.items, v.origin, v.origin, v.plan.cruise_speed_m_s)
    params = px4_params_for(wp)
    await _set_params(v, opts, params)
    v.stroke_params = params


async def _set_params(v: _Vehicle, opts: FlyOptions, params: dict[str, float]) -> None:
    """Set PX4 parameters for this flight; the vehicle's own values are saved first (to
    `opts.params_dir` when given, restoring what an interrupted run left: param_store) and put
    back by the wrap-up on every exit path."""
    if opts.params_dir is not None:
        from gcs_plugin.preflight.param_store import prepare_tuning

        prep = await prepare_tuning(v.link, params, opts.params_dir)
        v.params_file, v.params_restored_from_file = prep.path, prep.restored_from_file
        v.previous_params = dict(prep.own_values)
        v.params_restored = False
        await apply_params(v.link, params)
    else:
        v.previous_params = await apply_params(v.link, params)
        v.params_restored = False


async def _arm(swarm: SwarmController, vs: dict[str, _Vehicle], names: list[str]) -> list[str]:
    """Arm the named vehicles (each then ours to bring down); the names still ok after it."""
    for n in names:
        vs[n].armed_by_us = True
    for name, res in (await swarm.arm_all(names)).items():
        _fail(vs[name], "arm", res)
    return [n for n in names if vs[n].ok]


async def _fly_mission(swarm: SwarmController, vs: dict[str, _Vehicle], opts: FlyOptions,
                       on_update) -> float:
    """Tune, upload, arm, start together, monitor. Parameters are restored and the vehicles
    brought down by fly_swarm's wrap-up, on every exit path."""
    names = [n for n, v in vs.items() if v.ok]
    timelines = {n: mission_timeline(vs[n].plan, vs[n].origin, None if opts.tune else {})
                 for n in names}
    # PX4 times the mission itself: verified for every timing within the tolerance, before
    # anything is tuned or uploaded (SeparationError, exit 2)
    verify_mission_separation(timelines, {n: vs[n].origin for n in names},
                              {n: vs[n].plan.vehicle_id for n in names}, opts)
    if opts.tune and names:
        for name, res in (await swarm.each(lambda link: _tune(vs[link.name], opts),
                                           names)).items():
            _fail(vs[name], "set PX4 parameters", res)
        names = [n for n in names if vs[n].ok]
    missions = {n: vs[n].plan.items for n in names}
    for name, res in (await swarm.upload_all(missions)).items():
        _fail(vs[name], "upload_mission", res)
    fences = {n: vs[n].plan.fence_items for n in names if vs[n].ok and vs[n].plan.fence_items}
    if fences:
        for name, res in (await swarm.upload_geofence_all(fences)).items():
            _fail(vs[name], "upload_geofence", res)
    names = [n for n in names if vs[n].ok]
    names = await _arm(swarm, vs, names)
    if not names:
        return math.nan
    report = await swarm.start_all(names, lead_s=opts.start_lead_s)
    for name, res in report.results.items():
        _fail(vs[name], "start_mission", res)
    names = [n for n in names if vs[n].ok]
    corridors = {n: _painting_only(swarm, n, vs[n], Corridor(vs[n].path_enu_m,
                                                               opts.corridor_m))
                 for n in names if vs[n].path_enu_m is not None and len(vs[n].path_enu_m)}
    started = report.at_unix_s          # the agreed start instant of every mission
    watch = swarm.monitor(names, timeout_s=opts.timeout_s, corridors=corridors,
                          on_update=(lambda tr: on_update(tr.vehicle, tr)) if on_update else None,
                          **_battery_watch(opts))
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


async def guarded(swarm: SwarmController, vs: dict[str, _Vehicle], names: Sequence[str],
                  opts: FlyOptions, body, *, planned_s: dict | None = None,
                  start_unix_s: float | None = None, stop: asyncio.Event | None = None):
    """Await `body` (the monitor or the streams) with the swarm-wide live guards beside it
    (`gcs_plugin.swarm.separation_guard`): a pair closing below the minimum less the buffer, or
    (mission mode) a vehicle off its verified timing by more than the tolerance, holds every
    vehicle (`SwarmController.hold_everyone`) and sets `stop` (offboard streams end)."""
    from gcs_plugin.swarm.separation_guard import ScheduleGuard, SeparationGuard

    links = {n: vs[n].link for n in names}
    ids = {n: vs[n].plan.vehicle_id for n in names}

    async def trip(reason: str) -> None:
        if stop is not None:
            stop.set()
        await swarm.hold_everyone(list(names), reason)

    guards = {"separation": SeparationGuard(links, ids, opts.min_separation_m,
                                            opts.separation_buffer_m, trip,
                                            rate_hz=opts.guard_rate_hz)}
    if opts.require_fix is not None:
        from gcs_plugin.rtk.fix import FixGuard

        guards["gps_fix"] = FixGuard(links, ids, opts.require_fix, trip,
                                     grace_s=opts.fix_grace_s)
    if planned_s is not None and start_unix_s is not None:
        # vehicles the drop-out / battery policies handle (silent, dropped,
        # returning, …) are theirs: the schedule guard compares those flying or finished
        def active(name: str) -> bool:
            tr = swarm.tracks.get(name)
            if tr is None:
                return True
            # not heard for 0.3 s (3 samples at 10 Hz): its progress is unknown, not behind
            fresh = tr.last_heard_s is None or time.time() - tr.last_heard_s <= 0.3
            return fresh and tr.state in (FlightState.FLYING, FlightState.FINISHED)

        guards["schedule"] = ScheduleGuard(links, ids, planned_s, opts.timing_tolerance_s,
                                           trip, start_unix_s=start_unix_s, is_active=active)
    tasks = [asyncio.create_task(g.run()) for g in guards.values()]
    try:
        return await body
    finally:
        for t in tasks:
            t.cancel()
        await asyncio.gather(*tasks, return_exceptions=True)
        swarm.guards.update({k: g.to_json() for k, g in guards.items()})


def _battery_watch(opts: FlyOptions) -> dict:
    """swarm.monitor's mid-flight battery options from FlyOptions."""
    if opts.low_battery is None or opts.battery_reserve_frac <= 0:
        return {}
    return {"battery_floor_frac": opts.battery_reserve_frac,
            "low_battery_verb": opts.low_battery}


def _painting_only(swarm: SwarmController, name: str, v: _Vehicle, corridor: Corridor):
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


async def _fly_offboard(swarm: SwarmController, vs: dict[str, _Vehicle], opts: FlyOptions,
                        clock) -> float:
    from mission.setpoints import offboard_setpoints

    names = [n for n, v in vs.items() if v.ok and v.path_enu_m is not None and len(v.path_enu_m)]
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
    offsets = {n: o - base for n, o in offsets.items()}
    # What will be streamed is what is verified: the re-timed schedules, each from its offset.
    verify_streamed_separation({n: (vs[n].origin, schedules[n], offsets[n]) for n in names},
                               {n: vs[n].plan.vehicle_id for n in names}, opts.min_separation_m)
    for name, res in (await swarm.each(
            lambda link: _set_params(vs[link.name], opts, OFFBOARD_LOSS_PARAMS), names)).items():
        _fail(vs[name], "set PX4 offboard-loss action", res)
    names = [n for n in names if vs[n].ok]
    names = await _arm(swarm, vs, names)

    async def takeoff(link: VehicleLink) -> None:
        v = vs[link.name]
        first_up = float(schedules[link.name].pos_enu_m[0][2])
        home = await link.home()
        alt_rel = first_up + (v.origin.alt_amsl_m - home.alt_amsl_m)
        await link.takeoff(max(alt_rel, 1.0))
        try:
            async with asyncio.timeout(60.0):
                async for p in link.positions():
                    if p.alt_rel_home_m is not None and p.alt_rel_home_m > 0.9 * alt_rel:
                        break
        except TimeoutError:
            raise LinkError(link.name, "takeoff", f"did not reach {alt_rel:.1f} m") from None

    for name, res in (await swarm.each(takeoff, names)).items():
        _fail(vs[name], "takeoff", res)
    names = [n for n in names if vs[n].ok]

    stop = asyncio.Event()
    return await guarded(swarm, vs, names, opts,
                         _offboard_paint(swarm, vs, names, opts, schedules, offsets, clock, stop),
                         stop=stop)


async def _offboard_paint(swarm: SwarmController, vs: dict[str, _Vehicle], names: list[str],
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
        _fail(vs[name], "offboard transit", res)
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
        _fail(vs[name], "offboard", res)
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


def _summary(swarm: SwarmController, vs: dict[str, _Vehicle], opts: FlyOptions,
             start_spread_s: float, total_s: float) -> dict:
    out = []
    for name, v in vs.items():
        tr = swarm.tracks.get(name)
        entry: dict = {"id": v.plan.vehicle_id, "vehicle": name, "mode": opts.mode,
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
        planned_len = _path_length(v.path_enu_m)
        planned_s = _planned_duration_s(v)
        entry["planned_path_m"] = _r(planned_len)
        entry["planned_duration_s"] = _r(planned_s)
        entry["nominal_duration_s"] = _r(_nominal_duration_s(v))
        flown_s = (p1 - p0) if (p0 is not None and p1 is not None) else None
        entry["painted_duration_s"] = _r(flown_s)
        entry["behind_schedule_max_s"] = _r(_behind_schedule_max_s(v, tr))
        entry["time_vs_plan"] = _r(flown_s / planned_s) if (flown_s and planned_s) else None
        dev = None
        if v.recorder is not None and v.path_enu_m is not None and len(v.path_enu_m):
            flown = v.recorder.enu_between(p0, p1) if p0 is not None else np.empty((0, 3))
            if len(flown):
                dev = deviation_stats(flown, v.path_enu_m)
        entry["deviation_mean_m"] = _r(dev.mean_m) if dev else None
        entry["deviation_max_m"] = _r(dev.max_m) if dev else None
        entry["deviation_rmse_m"] = _r(dev.rmse_m) if dev else None
        entry["deviation_samples"] = dev.n_samples if dev else 0
        entry["battery"] = v.battery
        entry["light_output"] = v.light_output
        entry["light_commands"] = v.light_commands
        entry["reconnects"] = tr.reconnects if tr else 0
        entry["events"] = list(tr.events) if tr else []
        entry.update(_health_entry(v, tr))
        out.append(entry)
    return {"mode": opts.mode, "policy": opts.policy.value, "corridor_m": opts.corridor_m,
            "start_spread_s": _r(start_spread_s, 4),
            "total_s": _r(total_s), "vehicles": out,
            "failed": [e["vehicle"] for e in out if not e["ok"]]}


def _health_entry(v: _Vehicle, tr: VehicleTrack | None) -> dict:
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


def _painted_window(v: _Vehicle, tr: VehicleTrack | None) -> tuple[float | None, float | None]:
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


def _stroke_timing(v: _Vehicle):
    """(waypoint plan, PX4 parameters, acceptance radius) of a mission-mode stroke, or None."""
    if v.origin is None or v.path_enu_m is None or len(v.path_enu_m) < 2:
        return None
    wp = waypoint_plan_from_items(v.plan.items, v.origin, v.origin, v.plan.cruise_speed_m_s)
    return wp, v.stroke_params, acceptance_radius_m(v.plan.items)


def _behind_schedule_max_s(v: _Vehicle, tr: VehicleTrack | None) -> float | None:
    """Mission mode: the largest lag of a waypoint's reach time behind PX4's planned time
    (`mission.px4_tuning.px4_waypoint_times_s`), counted from the first waypoint (reached = MAVSDK's
    `current` moved past it)."""
    if tr is None or v.stream_start_s is not None or v.schedule_s is not None:
        return None
    wp_seq = [it.seq for it in v.plan.items if it.command == NAV_WAYPOINT]
    timing = _stroke_timing(v)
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


def _planned_duration_s(v: _Vehicle) -> float | None:
    """The honest planned time of the painted part: offboard, the streamed schedule's length;
    mission mode, what PX4 needs from the first to the last waypoint with the stroke's
    parameters (`mission.px4_tuning.px4_stroke_time_s`: stops at corners, speed caps, holds)."""
    if v.schedule_s is not None:
        return v.schedule_s
    timing = _stroke_timing(v)
    if timing is None:
        return None
    from mission.px4_tuning import px4_stroke_time_s

    return px4_stroke_time_s(*timing)


def _nominal_duration_s(v: _Vehicle) -> float | None:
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
