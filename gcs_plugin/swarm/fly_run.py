"""One `fly_swarm` call: its state and the steps mission and offboard mode share.

`FlyVehicle` is one vehicle's record through the flight (what it flies, what was set and sent,
why it was left out), `FlyRun` the run (the vehicles, the swarm, why it ended; its summary is
`gcs_plugin.swarm.fly_report`'s). The shared steps: `fail_step` (a vehicle that fails a step is
left out of the following ones), `set_params` (the vehicle's own values saved first, put back by
the wrap-up), `arm` and `guarded` (the swarm-wide live guards beside the flying part).
"""

from __future__ import annotations

import asyncio
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from gcs_plugin.links.base import VehicleLink
from gcs_plugin.swarm.end_action import EndReport
from gcs_plugin.swarm.execution import apply_params
from gcs_plugin.swarm.fleet import FlightState, SwarmController
from gcs_plugin.swarm.flight_record import FlightRecorder
from gcs_plugin.swarm.fly_options import FlyOptions, VehiclePlan
from gcs_plugin.swarm.fly_report import flight_summary
from gcs_plugin.swarm.fly_summary import write_json_atomic
from mission.model import GeoPoint


@dataclass
class FlyVehicle:
    """One vehicle through the flight: its plan and link, what was set and sent, what came
    back, and the step that left it out (`error`, `failed_step`)."""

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


def fail_step(v: FlyVehicle, step: str, res) -> None:
    """A failed swarm result (`fleet.VehicleResult`) leaves the vehicle out, with the first
    step it failed and why."""
    if not res.ok and not v.error:
        v.error, v.failed_step = res.error or "failed", step


@dataclass
class FlyRun:
    """One fly_swarm call: the vehicles, the swarm, what happened so far (for the summary)."""

    vs: dict[str, FlyVehicle]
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
        out = flight_summary(self.swarm, self.vs, self.opts, self.start_spread_s,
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
        streams the offboard setpoints (it fell 0.25 s behind with 8 vehicles). The thread
        still holds the GIL while it computes, so the next rewrite waits at least
        SUMMARY_SHARE_INVERSE times as long as the last one took (with 300 vehicles a rewrite
        every 2 s took the loop's time: no parameter answer was read within 10 s)."""
        wait_s = self.opts.summary_every_s
        while True:
            await asyncio.sleep(wait_s)
            t0 = time.monotonic()
            await asyncio.to_thread(self.write_summary, False)
            took_s = time.monotonic() - t0
            wait_s = max(self.opts.summary_every_s, SUMMARY_SHARE_INVERSE * took_s)


#: the periodic summary rewrite takes at most 1/this of the time (`FlyRun.write_periodically`)
SUMMARY_SHARE_INVERSE = 10


async def set_params(v: FlyVehicle, opts: FlyOptions, params: dict[str, float]) -> None:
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


async def arm(swarm: SwarmController, vs: dict[str, FlyVehicle], names: list[str]) -> list[str]:
    """Arm the named vehicles (each then ours to bring down); the names still ok after it."""
    for n in names:
        vs[n].armed_by_us = True
    for name, res in (await swarm.arm_all(names)).items():
        fail_step(vs[name], "arm", res)
    return [n for n in names if vs[n].ok]


async def guarded(swarm: SwarmController, vs: dict[str, FlyVehicle], names: Sequence[str],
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
