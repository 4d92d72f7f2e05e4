"""The live loop: frames → tracker → classifier → recognizer → session → planner → swarm.

Three parts, each usable alone:

- `Perception`: one hand (or none) per frame → `GestureReading` and debounced operator commands
  (the gesture package's classifier and `CommandRecognizer`).
- `SwarmExecutor`: carries out the session's effects on real vehicle links — take off (arm, climb
  to `takeoff_alt_m` above home), plan and fly a confirmed drawing, hold / land / return all, live
  following — and reports back to the session (`planning_started`, `plan_ready`, `plan_failed`,
  `vehicle_result`, `flight_finished`, `landed`). Painting flies in offboard mode with velocity
  and acceleration feed-forward (`mission.setpoints`, `swarm.execution.OffboardStreamer`), the
  most precise of the two modes measured on PX4 (DESIGN.md); every drone first climbs or descends
  from its hover point to its trajectory's start (light off, rest to rest), then all start at one
  agreed instant.
- `LiveLoop`: feeds commands into the session (from perception and from the console's buttons and
  mouse), runs the effects one after the other in a worker task — hold, land and return cancel a
  flight in progress — and keeps the console model up to date.

Planning: the mission pipeline (`mission.pipeline.trajectories_for_drawing`: alpha-beta smoothing,
canvas placement, resampling, timing) then `mission.swarm.plan_swarm` (formation copies, optimal
assignment, potential-field deconfliction, verified separation). A plan that fails its checks is
refused (the session goes back to drawing with the reason); it never reaches a vehicle.

Battery (`gcs_plugin.preflight.battery`, the time model of `mission.safety`): before arming, every
vehicle's charge must cover a take-off to `takeoff_alt_m` and a landing from there
(`hover_flight_time_s`) plus the reserve, else no vehicle is armed (`takeoff_failed`); before a
confirmed drawing is uploaded or streamed, every vehicle's latest charge must cover its transit
from where it hovers to its trajectory's start (at the plan's cruise speed), the trajectory and a
landing from the painting's highest point (`painting_flight_time_s`), else nothing is flown
(`plan_failed`: the swarm keeps hovering, the operator can land). The latest report of each link
is kept by a background consumer started at `connect`: the PLANNING → FLYING step then waits for
nothing, and a link whose stream does not replay its last value on a new subscription is checked
as well. Each check is kept in `SwarmExecutor.battery_checks`; the painting's is also in its plan
summary (`"battery"`, journaled with `plan_ready`).
"""

from __future__ import annotations

import asyncio
import contextlib
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from gcs_plugin import flight_defaults
from gcs_plugin.errors import DRONEPAINT_ERRORS, BatteryRefused, LinkError, UsageError
from gcs_plugin.links.base import BatterySample, VehicleLink
from gcs_plugin.operator.console.model import ConsoleModel, VehicleView
from gcs_plugin.operator.session import (
    Effect,
    FollowTarget,
    FormationChanged,
    Hold,
    Land,
    OperatorCommand,
    PlanAndFly,
    ReturnHome,
    Session,
    StartFollow,
    StopFollow,
    TakeOff,
)
from gcs_plugin.operator.supervisor import RestartPolicy, Supervisor
from gcs_plugin.preflight.battery import battery_verdict, first_battery_sample, no_report
from gcs_plugin.preflight.lights import ensure_light_output
from gcs_plugin.swarm.execution import Corridor, OffboardStreamer, Schedule
from gcs_plugin.swarm.flight_record import FlightRecorder
from gcs_plugin.swarm.separation_guard import SeparationGuard
from gesture.classifier import GestureClassifier, GestureReading
from gesture.commands import Command, CommandRecognizer
from gesture.hand import HandLandmarks
from mission.config import PlanConfig, SafetyLimits
from mission.geo import geodetic_to_enu
from mission.model import Trajectory
from mission.safety import hover_flight_time_s, painting_flight_time_s
from mission.setpoints import SetpointSchedule, offboard_setpoints
from mission.swarm import SwarmConfig, plan_swarm


class Perception:
    """Hand → reading → commands. `hand` None means no hand in the frame."""

    def __init__(self, classifier: GestureClassifier, recognizer: CommandRecognizer) -> None:
        self.classifier = classifier
        self.recognizer = recognizer

    def step(self, hand: HandLandmarks | None,
             t_s: float) -> tuple[GestureReading | None, list[Command]]:
        reading = None if hand is None else self.classifier.classify(hand)
        return reading, self.recognizer.update(reading, hand, t_s)


@dataclass(frozen=True)
class LiveConfig:
    """How the swarm flies what the session asks.

    plan: the mission pipeline's configuration (origin = ENU origin of every link).
    mode: "offboard" (stream setpoints: the most precise, needs the link) or "mission" (upload
        PX4 missions with the PX4 tuning of `mission.px4_tuning`, one agreed start, monitored
        with a corridor: survives link loss). Both start from the hover after take-off.
    swarm: formation, spacing and separation (the formation name comes from the session).
    takeoff_alt_m: hover altitude above home after take-off.
    rate_hz / profile / max_acc_m_s2 / drag_coeff: the offboard schedule and stream. The
        default profile "curvature" streams the plan's own time law: the swarm planner verified
        separation at those times, so re-timing one drone (e.g. "rest_to_rest", which stops at
        every kink a deconflicted path has) would void that check. retime_rest_to_rest: give
        the drawing PX4-feasible timing (stop at corners, `mission.setpoints` "rest_to_rest")
        *before* the swarm planner, so the verified times are the flown ones (offboard only:
        in mission mode PX4 times the flight itself, the pipeline's timing is kept). settle_s: hover
        at the drawing's first point before painting (all drones, after their transits).
    transit_speed_m_s: the light-off leg from the hover point to the trajectory start.
    corridor_m: a drone farther than this from its path is put into hold (execution.Corridor).
    endurance_s / battery_reserve_frac: the battery model of `mission.safety.check_battery`
        (a full battery's flight time; the fraction left at touchdown), checked before take-off
        and before each painting (module docstring); endurance_s None = no battery checks.
        Climb and descent speeds come from `plan.limits`. Defaults as `dronepaint fly`'s.
    battery_timeout_s: how long to wait for a vehicle's first battery report.
    require_fix: the GPS fix ("rtk-fixed" | "rtk-float" | "3d") every vehicle must keep while
        painting; one below it for 0.5 s holds the swarm (gcs_plugin.rtk.fix.FixGuard). None:
        not watched (`dronepaint run` checks it before the session and sets it).
    """

    plan: PlanConfig
    swarm: SwarmConfig = field(default_factory=SwarmConfig)
    mode: str = flight_defaults.MODE
    takeoff_alt_m: float = 5.0
    rate_hz: float = 20.0
    profile: str = "curvature"
    retime_rest_to_rest: bool = True
    settle_s: float = 5.0
    max_acc_m_s2: float = 2.0
    drag_coeff: float = flight_defaults.DRAG_PER_S
    transit_speed_m_s: float = 1.0
    corridor_m: float = flight_defaults.CORRIDOR_M
    start_lead_s: float = 1.5
    step_timeout_s: float = 60.0
    endurance_s: float | None = 900.0
    battery_reserve_frac: float = 0.25
    battery_timeout_s: float = 10.0
    require_fix: str | None = None

    def __post_init__(self) -> None:
        if self.mode not in ("offboard", "mission"):
            raise UsageError(f"mode must be 'offboard' or 'mission', got {self.mode!r}")
        if self.endurance_s is not None and not 0 < self.endurance_s < math.inf:
            raise UsageError(f"endurance_s must be > 0 s (None: no battery check), got "
                             f"{self.endurance_s!r}")
        if not 0.0 <= self.battery_reserve_frac < 1.0:
            raise UsageError(f"battery_reserve_frac must be in [0, 1), got "
                             f"{self.battery_reserve_frac!r}")
        if not self.battery_timeout_s > 0:
            raise UsageError(f"battery_timeout_s must be > 0 s, got {self.battery_timeout_s!r}")

    def battery_limits(self) -> SafetyLimits | None:
        """`plan.limits` with this endurance and reserve; None when the checks are off."""
        if self.endurance_s is None:
            return None
        return replace(self.plan.limits, endurance_s=self.endurance_s,
                       battery_reserve_frac=self.battery_reserve_frac)


@dataclass
class VehicleFlight:
    """One vehicle's part of one painting: what it was sent and when it flew it."""

    name: str
    trajectory: Trajectory              # the deconflicted plan (ENU, from plan_swarm)
    schedule: SetpointSchedule | None   # what was streamed, incl. the lead-in (offboard only)
    lead_in_s: float                    # schedule time at which `trajectory` begins
    started_unix_s: float | None = None
    finished_unix_s: float | None = None
    error: str = ""

    def light_runs(self) -> list[tuple[float, float, np.ndarray]]:
        """Painted runs of the streamed schedule: (t0 unix, t1 unix, positions (M, 3) ENU).

        Offboard only: in mission mode PX4 sets its own timing, so there is no schedule."""
        if self.started_unix_s is None or self.schedule is None:
            return []
        lo = np.asarray(self.schedule.light_on, dtype=bool)
        t = self.schedule.t_s - self.schedule.t_s[0]
        runs, i = [], 0
        while i < len(lo):
            if not lo[i]:
                i += 1
                continue
            j = i
            while j + 1 < len(lo) and lo[j + 1]:
                j += 1
            if j > i:
                runs.append((self.started_unix_s + float(t[i]), self.started_unix_s + float(t[j]),
                             self.schedule.pos_enu_m[i:j + 1]))
            i = j + 1
        return runs


@dataclass
class PaintingRecord:
    drawing_strokes: int
    formation: str
    summary: dict
    base_trajectory: Trajectory          # the drawing's single, undisturbed trajectory
    vehicles: dict[str, VehicleFlight]
    ok: bool = False


def _lead_in(traj: Trajectory, start_enu_m: np.ndarray, dt: float) -> Trajectory:
    """Prepend a straight light-off leg of `dt` seconds from `start_enu_m` to the first point.

    Every drone gets the same `dt`, so the verified plan's timing (and separation) is kept.
    """
    t = np.concatenate([[traj.t_s[0] - dt], traj.t_s])
    p = np.vstack([start_enu_m, traj.pos_enu_m])
    lo = np.concatenate([[False], traj.light_on])
    lo[1] = False
    c = np.vstack([traj.color_rgb[:1], traj.color_rgb])
    return Trajectory(t_s=t - t[0], pos_enu_m=p, light_on=lo, color_rgb=c)


def _rest_to_rest(traj: Trajectory, rate_hz: float, max_acc_m_s2: float) -> Trajectory:
    """The trajectory re-timed as PX4 can follow it: from rest to rest between corners.

    Done before the swarm planner, so the verified plan already has the feasible timing and
    streaming it unchanged keeps the drones' relative timing. Colour: each stroke's own.
    """
    sched = offboard_setpoints(traj, rate_hz=rate_hz, profile="rest_to_rest",
                               max_acc_m_s2=max_acc_m_s2)
    # colour of the nearest original sample
    d = np.linalg.norm(sched.pos_enu_m[:, None, :] - traj.pos_enu_m[None, ::5, :], axis=2)
    color = traj.color_rgb[::5][d.argmin(axis=1)]
    keep = np.concatenate([[True], np.diff(sched.t_s) > 1e-9])
    return Trajectory(t_s=sched.t_s[keep], pos_enu_m=sched.pos_enu_m[keep],
                      light_on=np.asarray(sched.light_on)[keep], color_rgb=color[keep])


def _hold_first(traj: Trajectory, hold_s: float) -> Trajectory:
    """Hover `hold_s` at the first point (light off) so every drone has settled there, whatever
    its transit from home, before the painting starts."""
    if hold_s <= 0:
        return traj
    t = np.concatenate([[0.0], traj.t_s - traj.t_s[0] + hold_s])
    lo = np.concatenate([[False], traj.light_on])
    lo[1] = False
    return Trajectory(t_s=t, pos_enu_m=np.vstack([traj.pos_enu_m[:1], traj.pos_enu_m]),
                      light_on=lo, color_rgb=np.vstack([traj.color_rgb[:1], traj.color_rgb]))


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
        self._follow_queue: asyncio.Queue | None = None
        self._follow_task: asyncio.Task | None = None
        #: the latest battery report per link name (kept from `connect` on)
        self.battery_latest: dict[str, BatterySample] = {}
        self._battery_seen: dict[str, asyncio.Event] = {}
        #: every battery check: {"check": "takeoff" | "painting", "t_s", "ok", "vehicles":
        #: {name: record (gcs_plugin.preflight.battery)}, "reason"}
        self.battery_checks: list[dict] = []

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
            self._battery_seen[link.name] = asyncio.Event()
            self._tasks.append(asyncio.create_task(self._watch_battery(link)))
            if self.model is not None:
                self._tasks.append(asyncio.create_task(self._feed_console(link)))
        self.log(f"{len(self.links)} vehicle(s) connected and ready")

    async def _watch_battery(self, link: VehicleLink) -> None:
        seen = self._battery_seen[link.name]
        async for b in link.batteries():
            self.battery_latest[link.name] = b
            seen.set()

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
        state: dict = {"pos": None, "mode": "", "armed": False, "bat": None, "light": False,
                       "prog": None}

        def push() -> None:
            assert self.model is not None
            self.model.set_vehicle(VehicleView(link.name, state["pos"], state["mode"],
                                               state["armed"], state["bat"], state["light"],
                                               state["prog"]))

        async def positions() -> None:
            async for p in link.positions():
                if p.pos_enu_m is not None:
                    state["pos"] = tuple(float(v) for v in p.pos_enu_m)
                    push()

        async def statuses() -> None:
            async for s in link.statuses():
                state.update(mode=s.flight_mode, armed=s.armed, light=s.light_on)
                push()

        async def batteries() -> None:
            async for b in link.batteries():
                state["bat"] = b.remaining_frac
                push()

        async def progress() -> None:
            async for m in link.mission_progress():
                state["prog"] = (m.current, m.total)
                push()

        async with asyncio.TaskGroup() as tg:
            for f in (positions, statuses, batteries, progress):
                tg.create_task(f())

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
    async def _battery_sample(self, link: VehicleLink) -> BatterySample:
        """The link's latest battery report; if none yet, wait up to `battery_timeout_s` for
        the first (from the background consumer, or read one where none runs)."""
        latest = self.battery_latest.get(link.name)
        if latest is not None:
            return latest
        timeout = self.cfg.battery_timeout_s
        seen = self._battery_seen.get(link.name)
        if seen is None:  # e.g. an executor whose connect() starts no consumer
            return await first_battery_sample(link, timeout)
        try:
            await asyncio.wait_for(seen.wait(), timeout)
        except TimeoutError:
            raise no_report(link.name, timeout) from None
        return self.battery_latest[link.name]

    async def check_batteries(self, check: str, phases: dict[str, dict]) -> str:
        """Check every link's charge against its flight `phases` ({name: `mission.safety`
        phases}); record the check in `battery_checks`; return "" or the refusal reason naming
        each refused vehicle and its numbers. Unchecked (voltage-only) reports pass."""
        limits = self.cfg.battery_limits()
        assert limits is not None
        records: dict[str, dict | None] = {}
        errors: dict[str, str] = {}

        async def one(k: int, link: VehicleLink) -> None:
            try:
                sample = await self._battery_sample(link)
                records[link.name] = battery_verdict(link.name, k + 1, sample,
                                                     phases[link.name], limits)
            except BatteryRefused as exc:
                records[link.name] = exc.record
                errors[link.name] = str(exc)

        await asyncio.gather(*(one(k, link) for k, link in enumerate(self.links)))
        reason = "; ".join(errors[x.name] for x in self.links if x.name in errors)
        self.battery_checks.append({"check": check, "t_s": self.now(), "ok": not errors,
                                    "vehicles": {x.name: records.get(x.name)
                                                 for x in self.links}, "reason": reason})
        unchecked = [n for n, r in records.items() if r is not None and not r["checked"]]
        if unchecked:
            self.log(f"{check} battery check: no charge reported by {', '.join(unchecked)} "
                     f"(voltage only): not checked")
        return reason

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
            base = _rest_to_rest(base, self.cfg.rate_hz, self.cfg.max_acc_m_s2)
        base = _hold_first(base, self.cfg.settle_s)
        homes = np.array([self.homes_enu_m[link.name] for link in self.links])
        swarm_cfg = replace(self.cfg.swarm, formation=formation)
        sp = plan_swarm([base], len(self.links), homes, swarm_cfg)
        summary = {"vehicles": len(self.links), "formation": formation,
                   "length_m": round(base.length_m, 3), "duration_s": round(base.duration_s, 3),
                   **sp.summary()}
        return base, list(sp.trajectories), summary

    async def plan_and_fly(self, eff: PlanAndFly) -> None:
        s = self.session
        s.planning_started(self.now())
        try:
            base, trajs, summary = self.plan(eff.drawing, eff.formation)
            missions = await self._missions(trajs) if self.cfg.mode == "mission" else None
            if self.cfg.battery_limits() is not None:
                reason = await self.check_batteries("painting", self.painting_phases(trajs))
                summary["battery"] = self.battery_checks[-1]["vehicles"]
                if reason:
                    s.plan_failed(self.now(), reason)
                    return
        except DRONEPAINT_ERRORS as exc:
            s.plan_failed(self.now(), str(exc))
            return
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

    async def _fly_offboard(self, rec: PaintingRecord, trajs: list[Trajectory]) -> bool:
        here = {link.name: self._position(link) for link in self.links}
        lead_s = max(2.0, *(float(np.linalg.norm(t.pos_enu_m[0] - here[link.name]))
                            / self.cfg.transit_speed_m_s * 1.5
                            for link, t in zip(self.links, trajs, strict=True)))
        for link, traj in zip(self.links, trajs, strict=True):
            full = _lead_in(traj, here[link.name], lead_s)
            sched = offboard_setpoints(full, rate_hz=self.cfg.rate_hz, profile=self.cfg.profile,
                                       max_acc_m_s2=self.cfg.max_acc_m_s2,
                                       drag_coeff=self.cfg.drag_coeff)
            rec.vehicles[link.name] = VehicleFlight(link.name, traj, sched,
                                                    float(full.t_s[-1] - traj.duration_s))
        at = self.unix() + self.cfg.start_lead_s + 1.0  # 1 s pre-stream, then the agreed start
        stop = asyncio.Event()

        async def fly(link: VehicleLink) -> None:
            vf = rec.vehicles[link.name]
            streamer = OffboardStreamer(link, rate_hz=self.cfg.rate_hz, clock=self.unix,
                                        corridor=Corridor(vf.schedule.pos_enu_m,
                                                          self.cfg.corridor_m), stop=stop)
            try:
                rep = await streamer.fly(Schedule.of(vf.schedule), start_at_unix_s=at)
            except LinkError as exc:   # one stream stopped: hold them all, they fly together
                await self._hold_swarm(stop, f"{link.name}'s stream stopped: {exc.detail}")
                raise
            vf.started_unix_s, vf.finished_unix_s = rep.started_unix_s, rep.finished_unix_s

        res = await self._with_guard(
            stop, rec, asyncio.gather(*(fly(link) for link in self.links),
                                      return_exceptions=True))
        ok = True
        for link, r in zip(self.links, res, strict=True):
            vf = rec.vehicles[link.name]
            if isinstance(r, BaseException):
                if not isinstance(r, Exception):
                    raise r
                vf.error, ok = str(r), False
        return ok

    async def _hold_swarm(self, stop: asyncio.Event, why: str) -> None:
        """Hold every vehicle (once) and end every stream of this painting."""
        if stop.is_set() or len(self.links) < 2:
            stop.set()
            return
        stop.set()
        self.log(f"swarm held: {why}")
        await asyncio.gather(*(link.hold() for link in self.links), return_exceptions=True)

    async def _with_guard(self, stop: asyncio.Event, rec: PaintingRecord, body):
        """Await `body` with the swarm-wide separation guard on telemetry beside it
        (`gcs_plugin.swarm.separation_guard`): two vehicles closing below the swarm's minimum less
        the buffer hold every vehicle; what it saw goes into the painting's summary."""
        guard = SeparationGuard({x.name: x for x in self.links},
                                {x.name: k + 1 for k, x in enumerate(self.links)},
                                self.cfg.swarm.min_separation_m,
                                flight_defaults.SEPARATION_BUFFER_M,
                                lambda why: self._hold_swarm(stop, why))
        tasks = [asyncio.create_task(guard.run())]
        fix_guard = None
        if self.cfg.require_fix is not None:
            from gcs_plugin.rtk.fix import FixGuard

            fix_guard = FixGuard({x.name: x for x in self.links},
                                 {x.name: k + 1 for k, x in enumerate(self.links)},
                                 self.cfg.require_fix, lambda why: self._hold_swarm(stop, why))
            tasks.append(asyncio.create_task(fix_guard.run()))
        try:
            return await body
        finally:
            for t in tasks:
                t.cancel()
            await asyncio.gather(*tasks, return_exceptions=True)
            rec.summary["separation_guard"] = guard.to_json()
            if fix_guard is not None:
                rec.summary["gps_fix_guard"] = fix_guard.to_json()

    async def _missions(self, trajs: list[Trajectory]):
        """Checked PX4 missions (from the hover: no take-off item, hold at the end)."""
        from mission.pipeline import plan_missions

        homes = [await link.home() for link in self.links]
        plan_cfg = replace(self.cfg.plan, takeoff=False, end_action="hold")
        return plan_missions(trajs, plan_cfg, homes)

    async def _fly_mission(self, rec: PaintingRecord, trajs: list[Trajectory], pr) -> bool:
        """Mission mode: PX4 tuning, verified upload, one agreed start, corridor monitor."""
        from gcs_plugin.swarm.execution import apply_params, restore_params
        from gcs_plugin.swarm.fleet import FlightState, SwarmController
        for link, traj in zip(self.links, trajs, strict=True):
            rec.vehicles[link.name] = VehicleFlight(link.name, traj, None, 0.0)
        swarm = SwarmController(self.links, clock=self.unix)
        here = {link.name: self._position(link) for link in self.links}
        previous: dict[str, dict[str, float]] = {}

        async def tune(link: VehicleLink, params: dict[str, float]) -> None:
            previous[link.name] = await apply_params(link, params)

        try:
            errors = await self._all_with("set PX4 parameters", tune,
                                          dict(zip([x.name for x in self.links],
                                                   pr.px4_params, strict=True)))
            up = await swarm.upload_all({link.name: vm.items for link, vm in
                                         zip(self.links, pr.missions, strict=True)
                                         if link.name not in errors})
            errors |= {n: f"upload: {r.error}" for n, r in up.items() if not r.ok}
            names = [x.name for x in self.links if x.name not in errors]
            if names:
                start = await swarm.start_all(names, lead_s=self.cfg.start_lead_s)
                errors |= {n: f"start: {r.error}" for n, r in start.results.items() if not r.ok}
                names = [n for n in names if n not in errors]
                # the corridor starts at the hover point: PX4 flies from there to the first item
                corridors = {n: Corridor(np.vstack([here[n], rec.vehicles[n].trajectory.pos_enu_m]),
                                         self.cfg.corridor_m).check for n in names}
                tracks = await swarm.monitor(names, timeout_s=600.0, corridors=corridors)
                for n, tr in tracks.items():
                    vf = rec.vehicles[n]
                    vf.started_unix_s, vf.finished_unix_s = tr.started_s, tr.finished_s
                    if tr.state is not FlightState.FINISHED:
                        errors[n] = f"{tr.state.value}: {tr.reason}".rstrip(": ")
        finally:
            for link in self.links:
                if link.name in previous:
                    with contextlib.suppress(*DRONEPAINT_ERRORS):
                        await restore_params(link, previous[link.name])
        for n, e in errors.items():
            rec.vehicles[n].error = e
        return not errors

    async def _all_with(self, step: str, fn, args: dict) -> dict[str, str]:
        """`_all` with a per-link argument: `fn(link, args[link.name])`."""
        return await self._all(step, lambda link: fn(link, args[link.name]))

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
        q: asyncio.Queue = asyncio.Queue()
        self._follow_queue = q

        async def source():
            while True:
                item = await q.get()
                yield item
                if item is None:
                    return

        self._follow_task = asyncio.create_task(follower.run(source()))

    def follow_target(self, eff: FollowTarget) -> None:
        if self._follow_queue is None:
            return
        from gcs_plugin.operator.following import CanvasPoint
        from mission.canvas import depth_to_canvas_z, pixels_to_canvas

        pc = self.cfg.plan
        xy = pixels_to_canvas(np.array([eff.pen_px]), self.session.image_size_px,
                              pc.canvas_width_m)[0]
        depth = None if eff.depth_m is None else np.array([eff.depth_m])
        z = float(depth_to_canvas_z(depth, 1, pc.depth_range_m, pc.depth_span_m)[0])
        self._follow_queue.put_nowait(CanvasPoint(self.unix(), (float(xy[0]), float(xy[1]), z)))

    async def _stop_follow(self) -> None:
        if self._follow_task is None:
            return
        assert self._follow_queue is not None
        self._follow_queue.put_nowait(None)
        try:
            await asyncio.wait_for(self._follow_task, 10.0)
        except (TimeoutError, *DRONEPAINT_ERRORS) as exc:
            self.log(f"live following ended: {exc}")
        self._follow_task = self._follow_queue = None


URGENT = (Hold, Land, ReturnHome)


class LiveLoop:
    """Commands into the session, effects to the executor (one at a time), state to the console.

    Urgent effects (hold, land, return) cancel a painting in progress before they run, and the
    effects still waiting that they supersede (take-off, painting, following, formation) are
    dropped, so nothing queued earlier runs before them. The loop's long-running tasks (the
    effect worker, the console pump) run under a `Supervisor`: one that dies is journaled
    (`task_restart`) and restarted with back-off (`restart_policy`).

    journal: where the supervisor records restarts (default: the session's journal).
    """

    def __init__(self, session: Session, executor: SwarmExecutor,
                 perception: Perception | None = None, model: ConsoleModel | None = None, *,
                 journal=None, restart_policy: RestartPolicy | None = None) -> None:
        self.session = session
        self.executor = executor
        self.perception = perception
        self.model = model
        self._queue: asyncio.Queue[Effect] = asyncio.Queue()
        self._current: asyncio.Task | None = None
        self.busy = asyncio.Event()
        self.idle = asyncio.Event()
        self.idle.set()
        self.errors: list[str] = []
        #: effects dropped because an urgent one superseded them (type names)
        self.superseded: list[str] = []
        self.supervisor = Supervisor(
            session.journal if journal is None else journal, policy=restart_policy,
            clock=getattr(executor, "now", time.monotonic), log=self._log)

    def _log(self, msg: str) -> None:
        log = getattr(self.executor, "log", None)
        if log is not None:
            log(msg)

    def start(self) -> None:
        self.supervisor.spawn("effects", self._work)

    def serve_console(self, inbox) -> None:
        """Pump the console's commands (`inbox`: a `CommandInbox` or asyncio.Queue), supervised."""
        self.supervisor.spawn("console", lambda: self.pump_console(inbox))

    async def stop(self) -> None:
        await self.supervisor.stop()
        if self._current is not None and not self._current.done():
            self._current.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._current

    def frame(self, hand: HandLandmarks | None, t_s: float) -> GestureReading | None:
        """One camera frame's hand (or None) through perception and the session."""
        assert self.perception is not None
        reading, cmds = self.perception.step(hand, t_s)
        if self.model is not None:
            self.model.t_s = t_s
            self.model.set_hand(None if hand is None else hand.landmarks_norm,
                                None if reading is None else reading.gesture,
                                None if reading is None else reading.confidence)
        for c in cmds:
            self.command(c)
        return reading

    def command(self, cmd: Command | OperatorCommand, source: str = "gesture") -> None:
        for eff in self.session.handle(cmd, source):
            if isinstance(eff, FollowTarget):
                self.executor.follow_target(eff)  # live, not queued behind anything
                continue
            if isinstance(eff, URGENT):
                self._supersede()
            self._queue.put_nowait(eff)
            self.idle.clear()

    def _supersede(self) -> None:
        """An urgent effect arrived: cancel the running one, drop waiting non-urgent ones."""
        if self._current is not None and not self._current.done():
            self._current.cancel()
        kept: list[Effect] = []
        while not self._queue.empty():
            eff = self._queue.get_nowait()
            if isinstance(eff, URGENT):
                kept.append(eff)
            else:
                self.superseded.append(type(eff).__name__)
        for eff in kept:
            self._queue.put_nowait(eff)

    async def _work(self) -> None:
        me = asyncio.current_task()
        try:
            while True:
                eff = await self._queue.get()
                self._current = asyncio.create_task(self.executor.execute(eff))
                try:
                    await self._current
                except asyncio.CancelledError:
                    if me is not None and me.cancelling():
                        raise
                except DRONEPAINT_ERRORS as exc:
                    self.errors.append(f"{type(eff).__name__}: {exc}")
                    self.executor.log(f"{type(eff).__name__} failed: {exc}")
                finally:
                    self._current = None
                if self._queue.empty():
                    self.idle.set()
        finally:  # died (the supervisor restarts it) or stopped: nothing runs now
            if self._queue.empty():
                self.idle.set()

    async def wait_idle(self, timeout_s: float) -> None:
        await asyncio.wait_for(self.idle.wait(), timeout_s)

    async def pump_console(self, queue) -> None:
        """Consume the console's commands (buttons, mouse) forever. A command the session
        refuses is journaled by the session; a project error while carrying one out is logged
        and the next command is taken; anything else ends the pump (its supervisor restarts
        it, see `serve_console`)."""
        while True:
            cmd = await queue.get()
            try:
                self.command(cmd, cmd.source)
            except DRONEPAINT_ERRORS as exc:
                self.errors.append(f"console {cmd.kind}: {exc}")
                self._log(f"console command {cmd.kind} failed: {exc}")


def finite_or_none(x: float | None) -> float | None:
    return None if x is None or not math.isfinite(x) else float(x)
