"""The swarm as one: connect, upload, synchronized start, monitoring, drop-outs, hold/land/RTL.

Every swarm-wide operation fans out with `asyncio.TaskGroup` and returns one `VehicleResult` per
vehicle: a vehicle's `DronePaintError` (link failure, rejection, timeout) becomes that vehicle's
result and never stops the others; any other exception is a bug and propagates.

Drop-out policy (a vehicle whose telemetry stops for `dropout_after_s` mid-flight):
- `hold_all` (default): every other vehicle holds where it is. Safe default: the formation was
  deconflicted for everybody flying the plan together; with one vehicle doing its own data-link
  failsafe, nobody should keep moving along a schedule that no longer holds. The operator decides
  (resume_all / land_all / return_all).
- `return_all`: every other vehicle returns to launch.
- `continue`: the others fly on.
The dropped vehicle itself runs PX4's data-link-loss failsafe (NAV_DLL_ACT). When its telemetry
comes back (MAVSDK reconnects by itself once heartbeats resume), it is marked reconnected; under
`continue` it is monitored to the end of its mission as before, under the other policies it is
held like the rest (its own failsafe may already have changed its mode).

Mid-flight battery (`monitor(battery_floor_frac=...)`): a vehicle whose reported charge falls
below the floor (`dronepaint fly`: the battery reserve) while flying is sent home
(`low_battery_verb="return"`) or down (`"land"`) — state `LOW_BATTERY`, recorded in its events —
and the others follow the policy as for a drop-out. A charge reported as unknown is not acted on.
"""

from __future__ import annotations

import asyncio
import enum
import time
from collections.abc import Awaitable, Callable, Mapping, Sequence
from dataclasses import dataclass, field

from gcs_plugin.errors import DRONEPAINT_ERRORS, LinkError, UsageError
from gcs_plugin.links.base import MissionProgress, PositionSample, VehicleLink, VehicleStatus
from mission.model import MissionItem


class DropoutPolicy(enum.Enum):
    CONTINUE = "continue"
    HOLD_ALL = "hold_all"
    RETURN_ALL = "return_all"

    @classmethod
    def parse(cls, text: str) -> DropoutPolicy:
        try:
            return cls(text.replace("-", "_"))
        except ValueError:
            names = ", ".join(p.value for p in cls)
            raise UsageError(f"unknown drop-out policy {text!r} (choose one of {names})") from None


@dataclass(frozen=True)
class VehicleResult:
    """One vehicle's outcome of a swarm operation; `error` says why it failed."""

    vehicle: str
    ok: bool
    duration_s: float
    error: str | None = None
    error_type: str | None = None
    value: object = None


@dataclass(frozen=True)
class StartReport:
    """When the start command left and was acknowledged, per vehicle (Unix seconds)."""

    at_unix_s: float
    sent_unix_s: Mapping[str, float]
    acked_unix_s: Mapping[str, float]
    results: Mapping[str, VehicleResult]

    @property
    def sent_spread_s(self) -> float:
        return _spread(self.sent_unix_s.values())

    @property
    def ack_spread_s(self) -> float:
        return _spread(self.acked_unix_s.values())


def _spread(values) -> float:
    v = list(values)
    return (max(v) - min(v)) if len(v) >= 2 else 0.0


class FlightState(enum.Enum):
    FLYING = "flying"
    FINISHED = "finished"
    DROPPED = "dropped"          # telemetry lost and not back
    HELD = "held"                # held by the drop-out policy or by the operator
    RETURNING = "returning"      # sent home by the drop-out policy
    CORRIDOR = "corridor"        # left its corridor: held
    FAILED = "failed"            # a command to it failed
    TIMEOUT = "timeout"          # mission not finished in time
    LOW_BATTERY = "low_battery"  # charge below the reserve: sent home / down


@dataclass
class VehicleTrack:
    """What the monitor knows about one vehicle during a flight (mutable, owned by the monitor)."""

    vehicle: str
    state: FlightState = FlightState.FLYING
    progress: MissionProgress | None = None
    status: VehicleStatus | None = None
    last_position: PositionSample | None = None
    last_heard_s: float | None = None
    items_reached: int = 0
    started_s: float | None = None
    finished_s: float | None = None
    reconnects: int = 0
    dropped_at_s: float | None = None
    reason: str = ""
    was_in_air: bool = False
    battery_frac: float | None = None   # latest reported charge 0..1 (None: unknown)
    events: list[str] = field(default_factory=list)
    progress_times: dict[int, float] = field(default_factory=dict)  # first time `current` == k


# A corridor check: the distance outside the corridor in metres (> 0 = breach), or None if fine.
CorridorCheck = Callable[[PositionSample], float | None]


class SwarmController:
    """Many `VehicleLink`s flown as one. Links are told apart by `link.name`."""

    def __init__(
        self,
        links: Sequence[VehicleLink],
        *,
        policy: DropoutPolicy = DropoutPolicy.HOLD_ALL,
        dropout_after_s: float = 3.0,
        clock: Callable[[], float] = time.time,
    ) -> None:
        names = [link.name for link in links]
        if len(set(names)) != len(names):
            raise UsageError(f"vehicle names must be unique, got {names}")
        self.links: dict[str, VehicleLink] = {link.name: link for link in links}
        self.policy = policy
        self.dropout_after_s = dropout_after_s
        self._clock = clock
        self.tracks: dict[str, VehicleTrack] = {}
        # what the live guards (gcs_plugin.swarm.separation_guard) saw, by guard name, for summaries
        self.guards: dict[str, dict] = {}

    async def hold_everyone(self, names: Sequence[str], reason: str) -> None:
        """A swarm-wide guard tripped: every vehicle still flying is held (HELD, `reason` in
        its events), whatever the drop-out policy; the fly wrap-up then lands them."""
        flying = [n for n in names if self.tracks.setdefault(n, VehicleTrack(n)).state
                  in (FlightState.FLYING, FlightState.DROPPED)]
        for n in flying:
            tr = self.tracks[n]
            tr.state, tr.reason = FlightState.HELD, f"swarm held: {reason}"
            tr.events.append(tr.reason)
        await asyncio.gather(*(self._command(n, "hold") for n in names),
                             return_exceptions=True)

    # ---------------------------------------------------------------- fan-out
    async def each(
        self,
        fn: Callable[[VehicleLink], Awaitable[object]],
        names: Sequence[str] | None = None,
    ) -> dict[str, VehicleResult]:
        """Run fn(link) for every (or the named) vehicle concurrently; a result per vehicle."""
        selected = list(names) if names is not None else list(self.links)
        results: dict[str, VehicleResult] = {}

        async def one(name: str) -> None:
            t0 = self._clock()
            try:
                value = await fn(self.links[name])
            except DRONEPAINT_ERRORS as exc:
                results[name] = VehicleResult(name, False, self._clock() - t0, str(exc),
                                              type(exc).__name__)
            else:
                results[name] = VehicleResult(name, True, self._clock() - t0, value=value)

        async with asyncio.TaskGroup() as tg:
            for name in selected:
                tg.create_task(one(name))
        return {name: results[name] for name in selected}

    async def connect_all(self, timeout_s: float = 20.0) -> dict[str, VehicleResult]:
        return await self.each(lambda link: link.connect(timeout_s))

    async def wait_ready_all(self, timeout_s: float = 30.0,
                             names: Sequence[str] | None = None) -> dict[str, VehicleResult]:
        return await self.each(lambda link: link.wait_ready(timeout_s), names)

    async def upload_all(self, missions: Mapping[str, Sequence[MissionItem]],
                         timeout_s: float = 60.0) -> dict[str, VehicleResult]:
        unknown = set(missions) - set(self.links)
        if unknown:
            raise UsageError(f"missions for unknown vehicles: {sorted(unknown)}")
        return await self.each(lambda link: link.upload_mission(missions[link.name], timeout_s),
                               list(missions))

    async def upload_geofence_all(self, fences: Mapping[str, Sequence[MissionItem]],
                                  timeout_s: float = 30.0) -> dict[str, VehicleResult]:
        return await self.each(lambda link: link.upload_geofence(fences[link.name], timeout_s),
                               [n for n in fences if fences[n]])

    async def arm_all(self, names: Sequence[str] | None = None,
                      timeout_s: float = 10.0) -> dict[str, VehicleResult]:
        return await self.each(lambda link: link.arm(timeout_s), names)

    async def hold_all(self, names: Sequence[str] | None = None) -> dict[str, VehicleResult]:
        return await self.each(lambda link: link.hold(), names)

    async def resume_all(self, names: Sequence[str] | None = None) -> dict[str, VehicleResult]:
        return await self.each(lambda link: link.resume(), names)

    async def land_all(self, names: Sequence[str] | None = None) -> dict[str, VehicleResult]:
        return await self.each(lambda link: link.land(), names)

    async def return_all(self, names: Sequence[str] | None = None) -> dict[str, VehicleResult]:
        return await self.each(lambda link: link.return_to_launch(), names)

    async def close_all(self) -> None:
        await self.each(lambda link: link.close())

    async def start_all(self, names: Sequence[str] | None = None, lead_s: float = 1.0,
                        timeout_s: float = 10.0) -> StartReport:
        """Start every mission at one agreed wall-clock instant `lead_s` from now.

        Each link sleeps until the instant and sends MISSION_START; `sent` is when it left,
        `acked` when the vehicle's COMMAND_ACK arrived. The ack spread is the start-time spread
        as the ground station can observe it.
        """
        at = self._clock() + lead_s
        sent: dict[str, float] = {}
        acked: dict[str, float] = {}

        async def start(link: VehicleLink) -> None:
            delay = at - self._clock()
            if delay > 0:
                await asyncio.sleep(delay)
            sent[link.name] = self._clock()
            await link.start_mission(None, timeout_s)
            acked[link.name] = self._clock()

        results = await self.each(start, names)
        for name, res in results.items():
            if res.ok:
                self.tracks.setdefault(name, VehicleTrack(name)).started_s = acked[name]
        return StartReport(at, sent, {n: acked[n] for n in acked}, results)

    # ---------------------------------------------------------------- monitoring
    async def monitor(
        self,
        names: Sequence[str] | None = None,
        *,
        timeout_s: float = 600.0,
        corridors: Mapping[str, CorridorCheck] | None = None,
        reconnect_grace_s: float = 10.0,
        disarm_grace_s: float = 3.0,
        on_update: Callable[[VehicleTrack], None] | None = None,
        poll_s: float = 0.1,
        battery_floor_frac: float | None = None,
        low_battery_verb: str = "return",
    ) -> dict[str, VehicleTrack]:
        """Watch the missions until every vehicle is finished, held, dropped or failed.

        A mission is finished when MAVSDK reports `current == total` (its convention for the
        last item reached) or the vehicle has landed and disarmed after flying. A vehicle whose
        corridor check reports a breach is put into hold (`CORRIDOR`). Drop-outs apply the
        policy once per drop-out to all vehicles still flying. A dropped vehicle is given
        `reconnect_grace_s` to come back before the monitor stops waiting for it. A vehicle
        still disarmed on the ground `disarm_grace_s` after its start has failed. With
        `battery_floor_frac`, a flying vehicle whose charge falls below it is sent home / down
        (`low_battery_verb` "return" or "land") and the policy applied to the others.
        """
        if low_battery_verb not in ("return", "land"):
            raise UsageError(f"low_battery_verb must be 'return' or 'land', "
                             f"not {low_battery_verb!r}")
        selected = list(names) if names is not None else list(self.links)
        corridors = corridors or {}
        now = self._clock()
        for name in selected:
            tr = self.tracks.setdefault(name, VehicleTrack(name))
            tr.state = FlightState.FLYING
            tr.started_s = tr.started_s or now
            tr.last_heard_s = now
        done = asyncio.Event()
        actions: list[asyncio.Task] = []

        def changed(tr: VehicleTrack) -> None:
            if on_update is not None:
                on_update(tr)

        async def on_positions(name: str) -> None:
            tr, check = self.tracks[name], corridors.get(name)
            async for p in self.links[name].positions():
                tr.last_position = p
                tr.last_heard_s = self._clock()
                if tr.state is FlightState.DROPPED:
                    tr.state = FlightState.FLYING if self.policy is DropoutPolicy.CONTINUE \
                        else FlightState.HELD
                    tr.reconnects += 1
                    tr.events.append(f"reconnected at {tr.last_heard_s:.1f}")
                    if tr.state is FlightState.HELD:
                        actions.append(asyncio.create_task(self._command(name, "hold")))
                    changed(tr)
                if check is not None and tr.state is FlightState.FLYING:
                    outside_m = check(p)
                    if outside_m is not None and outside_m > 0:
                        tr.state = FlightState.CORRIDOR
                        tr.reason = f"left its corridor by {outside_m:.2f} m at t={p.t_s:.1f}"
                        tr.events.append(tr.reason)
                        actions.append(asyncio.create_task(self._command(name, "hold")))
                        changed(tr)
                changed(tr)

        async def on_progress(name: str) -> None:
            tr = self.tracks[name]
            async for pr in self.links[name].mission_progress():
                tr.progress = pr
                tr.last_heard_s = self._clock()
                tr.progress_times.setdefault(pr.current, tr.last_heard_s)
                tr.items_reached = max(tr.items_reached, min(pr.current, pr.total))
                if pr.total > 0 and pr.current >= pr.total and tr.state is FlightState.FLYING:
                    self._finish(tr)
                changed(tr)

        async def on_status(name: str) -> None:
            tr = self.tracks[name]
            async for st in self.links[name].statuses():
                tr.status = st
                tr.was_in_air = tr.was_in_air or st.in_air
                if (tr.was_in_air and not st.in_air and not st.armed
                        and tr.state is FlightState.FLYING):
                    self._finish(tr)
                elif (not tr.was_in_air and not st.armed and tr.state is FlightState.FLYING
                      and self._clock() - (tr.started_s or self._clock()) > disarm_grace_s):
                    tr.state = FlightState.FAILED
                    tr.reason = ("disarmed on the ground without taking off (PX4 disarms "
                                 "an armed vehicle that does not take off: COM_DISARM_PRFLT)")
                    tr.events.append(tr.reason)
                changed(tr)

        async def on_battery(name: str) -> None:
            tr = self.tracks[name]
            async for b in self.links[name].batteries():
                tr.battery_frac = b.remaining_frac
                if (battery_floor_frac is None or b.remaining_frac is None
                        or b.remaining_frac >= battery_floor_frac
                        or tr.state is not FlightState.FLYING):
                    continue
                tr.state = FlightState.LOW_BATTERY
                tr.reason = (f"battery {b.remaining_frac:.0%} below the reserve "
                             f"{battery_floor_frac:.0%} at {self._clock():.1f}: "
                             f"{low_battery_verb}")
                tr.events.append(tr.reason)
                actions.append(asyncio.create_task(self._command(name, low_battery_verb)))
                actions.append(asyncio.create_task(
                    self._apply_policy(name, selected, why="low battery")))
                changed(tr)

        async def supervise() -> None:
            t_end = self._clock() + timeout_s
            while True:
                now = self._clock()
                for name in selected:
                    tr = self.tracks[name]
                    silent = now - (tr.last_heard_s or now)
                    if tr.state is not FlightState.DROPPED and silent > self.dropout_after_s \
                            and tr.state in (FlightState.FLYING, FlightState.HELD):
                        tr.state = FlightState.DROPPED
                        tr.dropped_at_s = now
                        tr.reason = f"no telemetry for {silent:.1f} s"
                        tr.events.append(f"dropped out at {now:.1f}: {tr.reason}")
                        changed(tr)
                        await self._apply_policy(name, selected)
                if all(self._settled(self.tracks[n], now, reconnect_grace_s) for n in selected):
                    break
                if now > t_end:
                    for n in selected:
                        tr = self.tracks[n]
                        if tr.state is FlightState.FLYING:
                            tr.state = FlightState.TIMEOUT
                            tr.reason = f"mission not finished within {timeout_s:g} s"
                            changed(tr)
                    break
                await asyncio.sleep(poll_s)
            done.set()

        tasks = []
        try:
            async with asyncio.TaskGroup() as tg:
                for name in selected:
                    tasks += [tg.create_task(on_positions(name)),
                              tg.create_task(on_progress(name)),
                              tg.create_task(on_status(name))]
                    if battery_floor_frac is not None:
                        tasks.append(tg.create_task(on_battery(name)))
                tasks.append(tg.create_task(supervise()))
                await done.wait()
                for t in tasks:
                    t.cancel()
        finally:
            for t in tasks:
                t.cancel()
        if actions:
            await asyncio.gather(*actions)
        return {n: self.tracks[n] for n in selected}

    def _finish(self, tr: VehicleTrack) -> None:
        tr.state = FlightState.FINISHED
        tr.finished_s = self._clock()
        if tr.progress is not None:
            tr.items_reached = tr.progress.total
        tr.events.append(f"finished at {tr.finished_s:.1f}")

    def _settled(self, tr: VehicleTrack, now: float, grace_s: float) -> bool:
        if tr.state is FlightState.FLYING:
            return False
        if tr.state is FlightState.DROPPED:
            return now - (tr.dropped_at_s or now) > grace_s
        return True

    async def _apply_policy(self, dropped: str, selected: Sequence[str],
                            why: str = "dropped out") -> None:
        if self.policy is DropoutPolicy.CONTINUE:
            return
        others = [n for n in selected if n != dropped
                  and self.tracks[n].state is FlightState.FLYING]
        verb = "hold" if self.policy is DropoutPolicy.HOLD_ALL else "return"
        state = FlightState.HELD if verb == "hold" else FlightState.RETURNING
        for n in others:
            tr = self.tracks[n]
            tr.state = state
            tr.reason = f"{self.policy.value}: {dropped} {why}"
            tr.events.append(tr.reason)
        await asyncio.gather(*(self._command(n, verb) for n in others))

    async def _command(self, name: str, verb: str) -> None:
        link, tr = self.links[name], self.tracks[name]
        try:
            if verb == "hold":
                await link.hold()
            elif verb == "return":
                await link.return_to_launch()
            elif verb == "land":
                await link.land()
            else:  # pragma: no cover - internal misuse
                raise ValueError(verb)
        except LinkError as exc:
            tr.state = FlightState.FAILED
            tr.reason = f"{verb} failed: {exc}"
            tr.events.append(tr.reason)
