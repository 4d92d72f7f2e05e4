"""The swarm executor: carries out the session's effects on real vehicle links and reports back.

Take off (arm, climb to `takeoff_alt_m` above home), plan and fly a confirmed drawing, hold /
land / return all, live following — and report back to the session (`planning_started`,
`plan_ready`, `plan_failed`, `vehicle_result`, `flight_finished`, `landed`). Painting flies in
offboard mode with velocity and acceleration feed-forward or as PX4 missions
(`gcs_plugin.operator.painting_flight`); every drone first climbs or descends from its hover
point to its trajectory's start (light off, rest to rest), then all start at one agreed instant.

Planning: the mission pipeline (`mission.pipeline.trajectories_for_drawing`: alpha-beta smoothing,
canvas placement, resampling, timing; `gcs_plugin.operator.painting_timing`) then
`mission.swarm.plan_swarm` (formation copies, optimal assignment, potential-field deconfliction,
verified separation). A plan that fails its checks is refused (the session goes back to drawing
with the reason); it never reaches a vehicle.

Battery (`gcs_plugin.operator.battery_checks`): before arming, every vehicle's charge must cover
a take-off and a landing plus the reserve, else no vehicle is armed (`takeoff_failed`); before a
confirmed drawing is uploaded or streamed, it must cover the painting's flight, else nothing is
flown (`plan_failed`: the swarm keeps hovering, the operator can land). Each check is kept in
`SwarmExecutor.battery_checks`; the painting's is also in its plan summary (`"battery"`,
journaled with `plan_ready`).
"""

from __future__ import annotations

import asyncio
import contextlib
import time
from collections.abc import Callable, Sequence
from dataclasses import replace

import numpy as np

from gcs_plugin.errors import DRONEPAINT_ERRORS, LinkError
from gcs_plugin.links.base import BatterySample, VehicleLink
from gcs_plugin.operator.battery_checks import BatteryChecks
from gcs_plugin.operator.console.model import ConsoleModel
from gcs_plugin.operator.console_feed import feed_console
from gcs_plugin.operator.effects import (
    Effect,
    FollowTarget,
    FormationChanged,
    Hold,
    Land,
    PlanAndFly,
    ReturnHome,
    StartFollow,
    StopFollow,
    TakeOff,
)
from gcs_plugin.operator.follow_feed import FollowFeed
from gcs_plugin.operator.live_config import LiveConfig
from gcs_plugin.operator.painting_flight import PaintingFlight
from gcs_plugin.operator.painting_record import PaintingRecord
from gcs_plugin.operator.painting_timing import hold_first, rest_to_rest
from gcs_plugin.operator.session import Session
from gcs_plugin.preflight.lights import ensure_light_output
from gcs_plugin.swarm.flight_record import FlightRecorder
from mission.geo import geodetic_to_enu
from mission.model import Trajectory
from mission.safety import hover_flight_time_s, painting_flight_time_s
from mission.swarm import plan_swarm


class SwarmExecutor:
    """Carries out session effects on `links` (see the module docstring).

    now: the session's clock (seconds), used to stamp feedback events.
    unix: wall clock for the agreed start instants (vehicles and streamers use Unix time).
    """

    def __init__(self, links: Sequence[VehicleLink], cfg: LiveConfig, session: Session, *,
                 model: ConsoleModel | None = None, now: Callable[[], float] = time.monotonic,
                 unix: Callable[[], float] = time.time,
                 log: Callable[[str], None] | None = None) -> None:
        self.links = list(links)
        self.cfg = cfg
        self.session = session
        self.model = model
        self.now = now
        self.unix = unix
        self.log = log or (lambda _m: None)
        self.recorders: dict[str, FlightRecorder] = {}  # by link name, once connected
        self.homes_enu_m: dict[str, np.ndarray] = {}
        self.paintings: list[PaintingRecord] = []
        self._tasks: list[asyncio.Task] = []
        self._follow = FollowFeed(lambda m: self.log(m))
        self._batteries = BatteryChecks(lambda: self.now(), lambda m: self.log(m))

    @property
    def battery_latest(self) -> dict[str, BatterySample]:
        """The latest battery report per link name (kept from `connect` on)."""
        return self._batteries.latest

    @property
    def battery_checks(self) -> list[dict]:
        """Every battery check (`BatteryChecks.checks`)."""
        return self._batteries.checks

    # ---- lifetime --------------------------------------------------------------------------
    async def connect(self, timeout_s: float = 30.0) -> None:
        """Connect and wait until every vehicle is ready; start telemetry recording."""
        for link in self.links:
            if hasattr(link, "enu_origin"):
                link.enu_origin = self.cfg.plan.origin
        await asyncio.gather(*(link.connect(timeout_s) for link in self.links))
        await asyncio.gather(*(link.wait_ready(timeout_s) for link in self.links))
        for link in self.links:
            self.recorders[link.name] = FlightRecorder(link)  # names are final once connected
            h = await link.home()
            self.homes_enu_m[link.name] = geodetic_to_enu(h.lat_deg, h.lon_deg, h.alt_amsl_m,
                                                          self.cfg.plan.origin)[0]
            self._tasks.append(asyncio.create_task(self.recorders[link.name].run()))
            self._tasks.append(asyncio.create_task(self._batteries.watch(link)))
            if self.model is not None:
                self._tasks.append(asyncio.create_task(self._feed_console(link)))
        self.log(f"{len(self.links)} vehicle(s) connected and ready")

    async def close(self) -> None:
        await self._stop_follow()
        for t in self._tasks:
            t.cancel()
        for t in self._tasks:
            with contextlib.suppress(asyncio.CancelledError, *DRONEPAINT_ERRORS):
                await t
        self._tasks.clear()
        for link in self.links:
            with contextlib.suppress(LinkError):
                await link.close()

    async def _feed_console(self, link: VehicleLink) -> None:
        assert self.model is not None
        await feed_console(link, self.model)

    # ---- effects ---------------------------------------------------------------------------
    async def execute(self, effect: Effect) -> None:
        if isinstance(effect, TakeOff):
            await self.takeoff()
        elif isinstance(effect, PlanAndFly):
            await self.plan_and_fly(effect)
        elif isinstance(effect, Land):
            await self._stop_follow()
            await self.land()
        elif isinstance(effect, ReturnHome):
            await self._stop_follow()
            await self.return_home()
        elif isinstance(effect, Hold):
            await self._stop_follow()
            await self._all("hold", lambda link: link.hold())
        elif isinstance(effect, StartFollow):
            await self.start_follow(effect.formation)
        elif isinstance(effect, FollowTarget):
            self.follow_target(effect)
        elif isinstance(effect, StopFollow):
            await self._stop_follow()
        elif isinstance(effect, FormationChanged):
            self.log(f"formation: {effect.formation}")

    async def _all(self, step: str, fn) -> dict[str, str]:
        """Run `fn(link)` on every link concurrently; {name: error text} of those that failed."""
        res = await asyncio.gather(*(asyncio.wait_for(fn(link), self.cfg.step_timeout_s)
                                     for link in self.links), return_exceptions=True)
        errors = {}
        for link, r in zip(self.links, res, strict=True):
            if isinstance(r, BaseException):
                if not isinstance(r, Exception):
                    raise r
                errors[link.name] = f"{step}: {r}"
        return errors

    async def _wait_alt(self, link: VehicleLink, alt_rel_m: float) -> None:
        async for p in link.positions():
            if p.alt_rel_home_m is not None and p.alt_rel_home_m >= 0.95 * alt_rel_m:
                return

    # ---- battery ---------------------------------------------------------------------------
    async def check_batteries(self, check: str, phases: dict[str, dict]) -> str:
        """Check every link's charge against its flight `phases` ({name: `mission.safety`
        phases}); record the check in `battery_checks`; return "" or the refusal reason naming
        each refused vehicle and its numbers. Unchecked (voltage-only) reports pass."""
        limits = self.cfg.battery_limits()
        assert limits is not None
        return await self._batteries.check(check, self.links, phases, limits,
                                           self.cfg.battery_timeout_s)

    def painting_phases(self, trajs: Sequence[Trajectory]) -> dict[str, dict]:
        """Each vehicle's painting flight (`mission.safety.painting_flight_time_s`): from where
        it is now to its trajectory's start at the plan's cruise speed, the trajectory, and a
        landing from its highest point."""
        limits = self.cfg.battery_limits() or self.cfg.plan.limits
        out = {}
        for link, traj in zip(self.links, trajs, strict=True):
            home_up = float(self.homes_enu_m[link.name][2])
            out[link.name] = painting_flight_time_s(
                traj.duration_s, self._position(link), traj.pos_enu_m[0],
                float(traj.pos_enu_m[:, 2].max()) - home_up, self.cfg.plan.speed_m_s, limits)
        return out

    # ---- take-off, painting, landing -------------------------------------------------------
    async def takeoff(self) -> None:
        alt = self.cfg.takeoff_alt_m
        limits = self.cfg.battery_limits()
        if limits is not None:
            reason = await self.check_batteries(
                "takeoff", {x.name: hover_flight_time_s(alt, limits) for x in self.links})
            if reason:  # nothing armed yet: nothing to land
                self.session.takeoff_failed(self.now(), reason)
                return
        errors = await self._all("light output",
                                 lambda link: ensure_light_output(link, self.cfg.plan.light))
        if errors:  # nothing armed yet: a light that cannot be driven paints nothing
            self.session.takeoff_failed(self.now(), "; ".join(errors.values()))
            return
        errors = await self._all("arm", lambda link: link.arm())
        if not errors:
            errors = await self._all("takeoff", lambda link: link.takeoff(alt))
        if not errors:
            errors = await self._all("climb", lambda link: self._wait_alt(link, alt))
        if errors:
            await self._all("land", lambda link: link.land())
            self.session.takeoff_failed(self.now(), "; ".join(errors.values()))
            return
        self.log(f"airborne at {alt:g} m")

    def plan(self, drawing, formation: str) -> tuple[Trajectory, list[Trajectory], dict]:
        """The base trajectory, one deconflicted trajectory per vehicle, and a summary."""
        from mission.pipeline import trajectories_for_drawing

        base = trajectories_for_drawing(drawing, self.cfg.plan)[0]
        if self.cfg.retime_rest_to_rest and self.cfg.mode == "offboard":
            base = rest_to_rest(base, self.cfg.rate_hz, self.cfg.max_acc_m_s2)
        base = hold_first(base, self.cfg.settle_s)
        homes = np.array([self.homes_enu_m[link.name] for link in self.links])
        swarm_cfg = replace(self.cfg.swarm, formation=formation)
        sp = plan_swarm([base], len(self.links), homes, swarm_cfg)
        summary = {"vehicles": len(self.links), "formation": formation,
                   "length_m": round(base.length_m, 3), "duration_s": round(base.duration_s, 3),
                   **sp.summary()}
        return base, list(sp.trajectories), summary

    async def _checked_plan(self, eff: PlanAndFly):
        """(base, trajectories, summary, missions or None) of a confirmed drawing, or None when
        the plan or the battery check refused it (the session is told why)."""
        try:
            base, trajs, summary = self.plan(eff.drawing, eff.formation)
            missions = await self._missions(trajs) if self.cfg.mode == "mission" else None
            if self.cfg.battery_limits() is not None:
                reason = await self.check_batteries("painting", self.painting_phases(trajs))
                summary["battery"] = self.battery_checks[-1]["vehicles"]
                if reason:
                    self.session.plan_failed(self.now(), reason)
                    return None
        except DRONEPAINT_ERRORS as exc:
            self.session.plan_failed(self.now(), str(exc))
            return None
        return base, trajs, summary, missions

    async def plan_and_fly(self, eff: PlanAndFly) -> None:
        s = self.session
        s.planning_started(self.now())
        planned = await self._checked_plan(eff)
        if planned is None:
            return
        base, trajs, summary, missions = planned
        s.plan_ready(self.now(), summary)
        if self.model is not None:
            self.model.planned_enu_m = [np.round(t.pos_enu_m[::4], 3).tolist() for t in trajs]
        rec = PaintingRecord(len(eff.drawing.strokes), eff.formation, summary, base, {})
        self.paintings.append(rec)
        if self.cfg.mode == "mission":
            ok = await self._fly_mission(rec, trajs, missions)
        else:
            ok = await self._fly_offboard(rec, trajs)
        rec.ok = ok
        for name, vf in rec.vehicles.items():
            s.vehicle_result(self.now(), name, {"ok": not vf.error, "error": vf.error,
                                                "mode": self.cfg.mode})
        s.flight_finished(self.now(), ok, "" if ok else "; ".join(
            f"{n}: {v.error}" for n, v in rec.vehicles.items() if v.error))

    def _painting_flight(self, rec: PaintingRecord) -> PaintingFlight:
        return PaintingFlight(self.links, self.cfg, rec, unix=self.unix, log=self.log,
                              run_all=self._all)

    async def _fly_offboard(self, rec: PaintingRecord, trajs: list[Trajectory]) -> bool:
        here = {link.name: self._position(link) for link in self.links}
        return await self._painting_flight(rec).offboard(trajs, here)

    async def _fly_mission(self, rec: PaintingRecord, trajs: list[Trajectory], pr) -> bool:
        here = {link.name: self._position(link) for link in self.links}
        return await self._painting_flight(rec).mission(trajs, pr, here)

    async def _missions(self, trajs: list[Trajectory]):
        """Checked PX4 missions (from the hover: no take-off item, hold at the end)."""
        from mission.pipeline import plan_missions

        homes = [await link.home() for link in self.links]
        plan_cfg = replace(self.cfg.plan, takeoff=False, end_action="hold")
        return plan_missions(trajs, plan_cfg, homes)

    def _position(self, link: VehicleLink) -> np.ndarray:
        rows = self.recorders[link.name].rows
        if rows:
            r = rows[-1]
            p = np.array([r["east_m"], r["north_m"], r["up_m"]], dtype=float)
            if np.all(np.isfinite(p)):
                return p
        h = self.homes_enu_m[link.name]
        return np.array([h[0], h[1], h[2] + self.cfg.takeoff_alt_m])

    async def _wait_disarmed(self, link: VehicleLink) -> None:
        async for st in link.statuses():
            if not st.armed and not st.in_air:
                return

    async def land(self) -> None:
        errors = await self._all("land", lambda link: link.land())
        errors |= await self._all("touchdown", self._wait_disarmed)
        if errors:
            self.log("landing: " + "; ".join(errors.values()))
        self.session.landed(self.now())

    async def return_home(self) -> None:
        errors = await self._all("return", lambda link: link.return_to_launch())
        errors |= await self._all("touchdown", lambda link: asyncio.wait_for(
            self._wait_disarmed(link), 120.0))
        if errors:
            self.log("return: " + "; ".join(errors.values()))
        self.session.landed(self.now())

    # ---- live following --------------------------------------------------------------------
    async def start_follow(self, formation: str) -> None:
        from gcs_plugin.operator.following import FollowConfig, LiveFollower
        from mission.formation import formation_offsets

        await self._stop_follow()
        sc = self.cfg.swarm
        offsets = formation_offsets(formation, len(self.links), sc.spacing_m, sc.heading_deg)
        pc = self.cfg.plan
        follower = LiveFollower(self.links, offsets, FollowConfig(
            heading_deg=pc.heading_deg, base_alt_m=pc.base_alt_m, rate_hz=self.cfg.rate_hz),
            clock=self.unix)
        self._follow.start(follower)

    def follow_target(self, eff: FollowTarget) -> None:
        if not self._follow.active:
            return
        from gcs_plugin.operator.following import CanvasPoint
        from mission.canvas import depth_to_canvas_z, pixels_to_canvas

        pc = self.cfg.plan
        xy = pixels_to_canvas(np.array([eff.pen_px]), self.session.image_size_px,
                              pc.canvas_width_m)[0]
        depth = None if eff.depth_m is None else np.array([eff.depth_m])
        z = float(depth_to_canvas_z(depth, 1, pc.depth_range_m, pc.depth_span_m)[0])
        self._follow.put(CanvasPoint(self.unix(), (float(xy[0]), float(xy[1]), z)))

    async def _stop_follow(self) -> None:
        await self._follow.stop()
