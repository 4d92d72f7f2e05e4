"""One flight of the swarm from planned missions to a summary: what `dronepaint fly` runs.

Mission mode (default; survives link loss, `fly_mission`): set the PX4 parameters the stroke
needs (`mission.px4_tuning`), upload (verified), arm, start all at one agreed instant, monitor
with a corridor around each planned path, optionally land, restore the parameters.

Offboard mode (most precise; needs the link, `fly_offboard`): arm, take off to the first point's
altitude, then stream each vehicle's feasible setpoint schedule (`mission.setpoints`) from one
agreed instant, with the corridor watched by the streamer, hold at the end, optionally land.

A vehicle that fails a step is left out of the following steps and reported with the reason;
the others go on. Telemetry of every vehicle is recorded from connect to the end.

The steps, one module each: what is flown and how (`fly_options`), the run's state and the
shared steps (`fly_run`), the checks before anything is set or armed (`fly_checks`), the two
modes, the wrap-up on every exit path (`fly_wrap_up`) and the summary (`fly_report`, time vs
plan explained there; written by `fly_summary`).
"""

from __future__ import annotations

import asyncio
import time
from collections.abc import Callable, Sequence
from pathlib import Path

from gcs_plugin.links.base import VehicleLink
from gcs_plugin.swarm.end_action import run_detached
from gcs_plugin.swarm.fleet import SwarmController, VehicleTrack
from gcs_plugin.swarm.flight_record import FlightRecorder
from gcs_plugin.swarm.fly_checks import (
    VehicleAirborne,
    check_battery,
    check_fix,
    light_output,
    refuse_airborne,
)
from gcs_plugin.swarm.fly_mission import fly_mission
from gcs_plugin.swarm.fly_offboard import fly_offboard
from gcs_plugin.swarm.fly_options import FlyOptions, VehiclePlan
from gcs_plugin.swarm.fly_run import FlyRun, FlyVehicle, fail_step
from gcs_plugin.swarm.fly_wrap_up import wrap_up
from mission.mission_paths import path_from_items

# the fly job's public names (its options, plans and refusals live in their step's module)
__all__ = ["FlyOptions", "VehicleAirborne", "VehiclePlan", "fly_swarm"]


async def fly_swarm(
    pairs: Sequence[tuple[VehiclePlan, VehicleLink]],
    opts: FlyOptions = FlyOptions(),  # noqa: B008  (frozen: one shared default is safe)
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
    vs = {link.name: FlyVehicle(plan, link) for plan, link in pairs}
    swarm = SwarmController([v.link for v in vs.values()], policy=opts.policy,
                            dropout_after_s=opts.dropout_after_s, clock=clock)
    run = FlyRun(vs, swarm, opts, clock, Path(log_dir) if log_dir is not None else None, clock(),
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
        await run_detached(wrap_up(run, writer))
    return run.summary(complete=True)


async def _connect_and_fly(run: FlyRun, on_update) -> None:
    vs, swarm, opts = run.vs, run.swarm, run.opts
    for name, res in (await swarm.connect_all(opts.connect_timeout_s)).items():
        fail_step(vs[name], "connect", res)
    names = [n for n, v in vs.items() if v.ok]
    for name, res in (await swarm.wait_ready_all(opts.ready_timeout_s, names)).items():
        fail_step(vs[name], "wait_ready", res)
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
    await refuse_airborne(vs)
    await check_fix(run)
    names = [n for n, v in vs.items() if v.ok]
    for name, res in (await swarm.each(lambda link: light_output(vs[link.name]),
                                       names)).items():
        fail_step(vs[name], "light output", res)
    if opts.endurance_s is not None:
        names = [n for n, v in vs.items() if v.ok]
        for name, res in (await swarm.each(lambda link: check_battery(vs[link.name], opts),
                                           names)).items():
            fail_step(vs[name], "battery check", res)
    if opts.mode == "mission":
        run.start_spread_s = await fly_mission(swarm, vs, opts, on_update)
    else:
        run.start_spread_s = await fly_offboard(swarm, vs, opts, run.clock)
