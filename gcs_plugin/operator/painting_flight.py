"""Flying one planned painting on the live swarm, from the hover, in either mode:

- offboard (`PaintingFlight.offboard`): every drone's schedule (`mission.setpoints`, velocity and
  acceleration feed-forward) starts with a light-off leg from its hover point to its trajectory's
  start, the same length for all, then all start at one agreed instant
  (`swarm.execution.OffboardStreamer`); the swarm-wide separation guard (and the fix guard when
  `LiveConfig.require_fix`) watch telemetry beside it, and a stream that stops holds them all;
- mission (`PaintingFlight.mission`): PX4 tuning for the stroke, verified upload, one agreed
  start, each vehicle monitored inside its corridor; the PX4 parameters are restored after.

Each vehicle's part is written into the painting's `PaintingRecord`.
"""

from __future__ import annotations

import asyncio
import contextlib
from collections.abc import Awaitable, Callable, Sequence

import numpy as np

from gcs_plugin import flight_defaults
from gcs_plugin.errors import DRONEPAINT_ERRORS, LinkError
from gcs_plugin.links.base import VehicleLink
from gcs_plugin.operator.live_config import LiveConfig
from gcs_plugin.operator.painting_record import PaintingRecord, VehicleFlight
from gcs_plugin.operator.painting_timing import lead_in
from gcs_plugin.swarm.execution import Corridor, OffboardStreamer, Schedule
from gcs_plugin.swarm.separation_guard import SeparationGuard
from mission.model import Trajectory
from mission.setpoints import offboard_setpoints

#: `SwarmExecutor._all`: run a step on every link, {name: error} of those that failed
RunAll = Callable[[str, Callable[[VehicleLink], Awaitable]], Awaitable[dict[str, str]]]


class PaintingFlight:
    """One painting flown on `links` into `rec` (see the module docstring).

    unix: the wall clock of the agreed start instants; log: the executor's log; run_all: the
    executor's per-link step runner (timeouts and error texts as every other step's).
    """

    def __init__(self, links: Sequence[VehicleLink], cfg: LiveConfig, rec: PaintingRecord, *,
                 unix: Callable[[], float], log: Callable[[str], None], run_all: RunAll) -> None:
        self.links = list(links)
        self.cfg = cfg
        self.rec = rec
        self.unix = unix
        self.log = log
        self.run_all = run_all
        self.stop = asyncio.Event()   # set: every stream of this painting ends

    # ---- offboard --------------------------------------------------------------------------
    async def offboard(self, trajs: list[Trajectory], here: dict[str, np.ndarray]) -> bool:
        """Stream every drone's schedule from `here` (its hover point); True if all finished."""
        self._schedules(trajs, here)
        at = self.unix() + self.cfg.start_lead_s + 1.0  # 1 s pre-stream, then the agreed start
        res = await self._guarded(asyncio.gather(*(self._stream(link, at) for link in self.links),
                                                 return_exceptions=True))
        ok = True
        for link, r in zip(self.links, res, strict=True):
            if isinstance(r, BaseException):
                if not isinstance(r, Exception):
                    raise r
                self.rec.vehicles[link.name].error, ok = str(r), False
        return ok

    def _schedules(self, trajs: list[Trajectory], here: dict[str, np.ndarray]) -> None:
        """Each drone's setpoint schedule: the same light-off lead-in for all, then its plan."""
        cfg = self.cfg
        lead_s = max(2.0, *(float(np.linalg.norm(t.pos_enu_m[0] - here[link.name]))
                            / cfg.transit_speed_m_s * 1.5
                            for link, t in zip(self.links, trajs, strict=True)))
        for link, traj in zip(self.links, trajs, strict=True):
            full = lead_in(traj, here[link.name], lead_s)
            sched = offboard_setpoints(full, rate_hz=cfg.rate_hz, profile=cfg.profile,
                                       max_acc_m_s2=cfg.max_acc_m_s2, drag_coeff=cfg.drag_coeff)
            self.rec.vehicles[link.name] = VehicleFlight(link.name, traj, sched,
                                                         float(full.t_s[-1] - traj.duration_s))

    async def _stream(self, link: VehicleLink, at_unix_s: float) -> None:
        vf = self.rec.vehicles[link.name]
        streamer = OffboardStreamer(link, rate_hz=self.cfg.rate_hz, clock=self.unix,
                                    corridor=Corridor(vf.schedule.pos_enu_m, self.cfg.corridor_m),
                                    stop=self.stop)
        try:
            rep = await streamer.fly(Schedule.of(vf.schedule), start_at_unix_s=at_unix_s)
        except LinkError as exc:   # one stream stopped: hold them all, they fly together
            await self._hold_swarm(f"{link.name}'s stream stopped: {exc.detail}")
            raise
        vf.started_unix_s, vf.finished_unix_s = rep.started_unix_s, rep.finished_unix_s

    async def _hold_swarm(self, why: str) -> None:
        """Hold every vehicle (once) and end every stream of this painting."""
        if self.stop.is_set() or len(self.links) < 2:
            self.stop.set()
            return
        self.stop.set()
        self.log(f"swarm held: {why}")
        await asyncio.gather(*(link.hold() for link in self.links), return_exceptions=True)

    async def _guarded(self, body):
        """Await `body` with the swarm-wide separation guard on telemetry beside it
        (`gcs_plugin.swarm.separation_guard`): two vehicles closing below the swarm's minimum less
        the buffer hold every vehicle; what it saw goes into the painting's summary."""
        by_name = {x.name: x for x in self.links}
        ids = {x.name: k + 1 for k, x in enumerate(self.links)}
        guard = SeparationGuard(by_name, ids, self.cfg.swarm.min_separation_m,
                                flight_defaults.SEPARATION_BUFFER_M, self._hold_swarm)
        tasks = [asyncio.create_task(guard.run())]
        fix_guard = None
        if self.cfg.require_fix is not None:
            from gcs_plugin.rtk.fix import FixGuard

            fix_guard = FixGuard(by_name, ids, self.cfg.require_fix, self._hold_swarm)
            tasks.append(asyncio.create_task(fix_guard.run()))
        try:
            return await body
        finally:
            for t in tasks:
                t.cancel()
            await asyncio.gather(*tasks, return_exceptions=True)
            self.rec.summary["separation_guard"] = guard.to_json()
            if fix_guard is not None:
                self.rec.summary["gps_fix_guard"] = fix_guard.to_json()

    # ---- mission ---------------------------------------------------------------------------
    async def mission(self, trajs: list[Trajectory], pr, here: dict[str, np.ndarray]) -> bool:
        """Fly `pr` (`mission.pipeline.plan_missions` of `trajs`) from `here`; True if all
        finished. A vehicle that fails a step is named in its `VehicleFlight.error`."""
        from gcs_plugin.swarm.execution import restore_params
        from gcs_plugin.swarm.fleet import SwarmController

        for link, traj in zip(self.links, trajs, strict=True):
            self.rec.vehicles[link.name] = VehicleFlight(link.name, traj, None, 0.0)
        swarm = SwarmController(self.links, clock=self.unix)
        previous: dict[str, dict[str, float]] = {}
        try:
            errors = await self._tune(pr.px4_params, previous)
            await self._fly_missions(swarm, pr.missions, here, errors)
        finally:
            for link in self.links:
                if link.name in previous:
                    with contextlib.suppress(*DRONEPAINT_ERRORS):
                        await restore_params(link, previous[link.name])
        for n, e in errors.items():
            self.rec.vehicles[n].error = e
        return not errors

    async def _tune(self, px4_params: Sequence[dict[str, float]],
                    previous: dict[str, dict[str, float]]) -> dict[str, str]:
        """Set each vehicle's PX4 parameters for the stroke, keeping what they were."""
        from gcs_plugin.swarm.execution import apply_params

        params = dict(zip([x.name for x in self.links], px4_params, strict=True))

        async def tune(link: VehicleLink) -> None:
            previous[link.name] = await apply_params(link, params[link.name])

        return await self.run_all("set PX4 parameters", tune)

    async def _fly_missions(self, swarm, missions, here: dict[str, np.ndarray],
                            errors: dict[str, str]) -> None:
        """Upload, one agreed start, monitor inside the corridors; failures into `errors`."""
        from gcs_plugin.swarm.fleet import FlightState

        up = await swarm.upload_all({link.name: vm.items for link, vm in
                                     zip(self.links, missions, strict=True)
                                     if link.name not in errors})
        errors |= {n: f"upload: {r.error}" for n, r in up.items() if not r.ok}
        names = [x.name for x in self.links if x.name not in errors]
        if not names:
            return
        start = await swarm.start_all(names, lead_s=self.cfg.start_lead_s)
        errors |= {n: f"start: {r.error}" for n, r in start.results.items() if not r.ok}
        names = [n for n in names if n not in errors]
        # the corridor starts at the hover point: PX4 flies from there to the first item
        corridors = {n: Corridor(np.vstack([here[n], self.rec.vehicles[n].trajectory.pos_enu_m]),
                                 self.cfg.corridor_m).check for n in names}
        tracks = await swarm.monitor(names, timeout_s=self.cfg.mission_timeout_s,
                                     corridors=corridors)
        for n, tr in tracks.items():
            vf = self.rec.vehicles[n]
            vf.started_unix_s, vf.finished_unix_s = tr.started_s, tr.finished_s
            if tr.state is not FlightState.FINISHED:
                errors[n] = f"{tr.state.value}: {tr.reason}".rstrip(": ")
