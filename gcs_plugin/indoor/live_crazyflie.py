"""The live loop's executor for Crazyflies indoors (`dronepaint run … --crazyflie URI[,URI…]`).

Same session effects and the same planning as `gcs_plugin.operator.executor.SwarmExecutor` (mission
pipeline, `mission.swarm.plan_swarm`, the formation from the session), flown the way
`indoor.crazyflie_fly` flies a plan: the indoor check (`mission.indoor.check_indoor`: box,
speed and acceleration limits, separation) on the trajectories and their poly7 fits before
anything moves, every drone to its start (high-level go-to, light off), upload, one agreed start
instant, follow to the end. The frame is the motion-capture frame (ENU metres, no GPS): the
plan's canvas is placed from that frame's origin (`LiveConfig.plan.origin` is only a label),
and each drone's home is where it stands when connected. Return-to-launch lands where the drone
is (a Crazyflie has no launch point); live following is not offered (logged and ignored).
"""

from __future__ import annotations

import asyncio
import contextlib
import time
from collections.abc import Callable, Sequence

import numpy as np

from gcs_plugin.errors import DRONEPAINT_ERRORS
from gcs_plugin.indoor.crazyflie_fly import (
    CrazyflieFlyOptions,
    deviation_vs_trajectory,
    start_mocap,
    stop_mocap,
)
from gcs_plugin.operator.executor import SwarmExecutor
from gcs_plugin.operator.live_config import LiveConfig
from gcs_plugin.operator.painting_record import PaintingRecord, VehicleFlight
from gcs_plugin.operator.session import Session
from mission.model import Trajectory


class CrazyflieExecutor(SwarmExecutor):
    """`SwarmExecutor` for `gcs_plugin.links.crazyflie.CrazyflieLink`s (see the module doc)."""

    def __init__(self, links: Sequence, cfg: LiveConfig, session: Session, *,
                 cf_opts: CrazyflieFlyOptions | None = None, mocap_connect=None,
                 landed_below_m: float = 0.08, **kw) -> None:
        super().__init__(links, cfg, session, **kw)
        self.cf_opts = cf_opts or CrazyflieFlyOptions()
        self._mocap_connect = mocap_connect
        self._mocap: tuple = (None, None)
        self.landed_below_m = landed_below_m
        self._cf_plans: dict[str, object] = {}
        #: last painting, per link name: (mean, max) distance flown vs trajectory (m)
        self.deviations: dict[str, tuple[float | None, float | None]] = {}

    async def connect(self, timeout_s: float = 30.0) -> None:
        from gcs_plugin.swarm.flight_record import FlightRecorder

        await asyncio.gather(*(link.connect(timeout_s) for link in self.links))
        self._mocap = await start_mocap(self.cf_opts, self.links, self._mocap_connect)
        await asyncio.gather(*(link.wait_ready(timeout_s) for link in self.links))
        for link in self.links:
            p = link.position_m()
            if p is None:
                await link.position_hub.wait_for(lambda s: s.pos_enu_m is not None, timeout_s)
                p = link.position_m()
            self.homes_enu_m[link.name] = np.asarray(p, dtype=float)
            self.recorders[link.name] = FlightRecorder(link)
            self._tasks.append(asyncio.create_task(self.recorders[link.name].run()))
            if self.model is not None:
                self._tasks.append(asyncio.create_task(self._feed_console(link)))
        self.log(f"{len(self.links)} Crazyflie(s) connected and ready")

    async def close(self) -> None:
        with contextlib.suppress(*DRONEPAINT_ERRORS):
            await stop_mocap(*self._mocap)
        self._mocap = (None, None)
        await super().close()

    def _position(self, link) -> np.ndarray:
        p = link.position_m()
        if p is not None and np.all(np.isfinite(p)):
            return np.asarray(p, dtype=float)
        return super()._position(link)

    async def takeoff(self) -> None:
        alt = self.cfg.takeoff_alt_m
        errors = await self._all("takeoff", lambda link: link.takeoff(alt))
        if errors:
            await self._all("land", lambda link: link.land())
            self.session.takeoff_failed(self.now(), "; ".join(errors.values()))
            return
        self.log(f"airborne at {alt:g} m")

    def plan(self, drawing, formation: str):
        """`SwarmExecutor.plan`, then the indoor check on the trajectories and their fits."""
        from mission.crazyflie_trajectory import plan_crazyflie_trajectory
        from mission.indoor import FlightBox, IndoorLimits, check_indoor

        base, trajs, summary = super().plan(drawing, formation)
        names = [link.name for link in self.links]
        fits = [plan_crazyflie_trajectory(t, vehicle=n) for n, t in zip(names, trajs, strict=True)]
        limits = IndoorLimits(box=self.cf_opts.box or FlightBox())
        if self.cf_opts.min_separation_m is not None:
            from dataclasses import replace

            limits = replace(limits, min_separation_m=self.cf_opts.min_separation_m)
        summary["indoor"] = check_indoor(trajs, limits, plans=fits,
                                         vehicle_ids=list(range(1, len(trajs) + 1)))
        self._cf_plans = dict(zip(names, fits, strict=True))
        return base, trajs, summary

    async def _fly_offboard(self, rec: PaintingRecord, trajs: list[Trajectory]) -> bool:
        """Fly the fitted trajectories: to the starts, upload, one agreed start, to the end."""
        speed = self.cf_opts.transit_speed_m_s
        for link, traj in zip(self.links, trajs, strict=True):
            rec.vehicles[link.name] = VehicleFlight(link.name, traj, None, 0.0)

        async def to_start(link) -> None:
            start = rec.vehicles[link.name].trajectory.pos_enu_m[0]
            d = float(np.linalg.norm(start - self._position(link)))
            await link.goto_m(start, max(d / speed, 1.0))

        async def upload(link) -> None:
            await link.upload_trajectory(self._cf_plans[link.name])

        tracks: dict[str, list] = {link.name: [] for link in self.links}

        async def record(link) -> None:
            async for s in link.positions():
                tracks[link.name].append((s.t_s, s.pos_enu_m))

        errors = await self._all("to start", to_start)
        if not errors:
            errors = await self._all("upload", upload)
        recorders = [asyncio.create_task(record(link)) for link in self.links]
        if not errors:
            at = self.unix() + self.cfg.start_lead_s
            errors = await self._all("start", lambda link: link.start_mission(at))
            duration = max(p.duration_s for p in self._cf_plans.values())
            if not errors:
                for vf in rec.vehicles.values():
                    vf.started_unix_s = at
                res = await asyncio.gather(*(link.wait_finished(duration + 30.0)
                                             for link in self.links), return_exceptions=True)
                for link, r in zip(self.links, res, strict=True):
                    if isinstance(r, BaseException):
                        if not isinstance(r, Exception):
                            raise r
                        errors[link.name] = f"trajectory: {r}"
                    else:
                        rec.vehicles[link.name].finished_unix_s = self.unix()
                        mean, mx = deviation_vs_trajectory(
                            tracks[link.name], rec.vehicles[link.name].trajectory, at)
                        self.deviations[link.name] = (mean, mx)
                        if mean is not None:
                            self.log(f"{link.name}: deviation from the trajectory mean "
                                     f"{mean:.3f} m max {mx:.3f} m")
        for r in recorders:
            r.cancel()
        if errors:
            await self._all("hold", lambda link: link.hold())
        for n, e in errors.items():
            rec.vehicles[n].error = e
        return not errors

    async def _wait_landed(self, link) -> None:
        await link.position_hub.wait_for(
            lambda s: s.pos_enu_m is not None and s.pos_enu_m[2] < self.landed_below_m,
            self.cfg.step_timeout_s)

    async def land(self) -> None:
        errors = await self._all("land", lambda link: link.land())
        errors |= await self._all("touchdown", self._wait_landed)
        if errors:
            self.log("landing: " + "; ".join(errors.values()))
        self.session.landed(self.now())

    async def return_home(self) -> None:
        await self.land()  # indoors there is no launch point to return to

    async def start_follow(self, formation: str) -> None:
        self.log("live following is not available for Crazyflies: ignored")


def crazyflie_links(uris: Sequence[str], clock: Callable[[], float] = time.time) -> list:
    from gcs_plugin.links.crazyflie import CrazyflieLink

    return [CrazyflieLink(u, clock=clock) for u in uris]
