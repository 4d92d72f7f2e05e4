"""How a stroke is flown on PX4 (issue 9): parameters, offboard streaming, corridor watch.

- `tuned_params(link, params)`: an async context manager that sets the PX4 parameters a stroke
  needs (`mission.px4_tuning`) before a mission-mode flight and restores the vehicle's previous
  values afterwards, also when the flight fails.
- `OffboardStreamer`: flies a timed setpoint schedule (position + velocity + acceleration, ENU)
  in OFFBOARD at a fixed rate (20-50 Hz): streams the first setpoint for `pre_stream_s` before
  switching (PX4 refuses OFFBOARD without a live stream), then the schedule on the wall clock,
  and holds (AUTO.LOITER) on link trouble (a failed send, telemetry silent for `link_timeout_s`)
  or when the loop cannot keep its rate (`max_late_s` behind: 0.5 s, half PX4's offboard-loss
  timeout COM_OF_LOSS_T of 1 s, during which PX4 keeps the last setpoint).
- `Corridor`: the distance of a position from the planned path, beyond `corridor_m` a breach.
  The swarm monitor (mission mode) and the streamer (offboard mode) put a vehicle that leaves
  it into hold and report it — never left to fly on (DESIGN.md: a missed waypoint once sent a
  PX4 vehicle 86 m along the segment's extension).
"""

from __future__ import annotations

import asyncio
import contextlib
import time
from collections.abc import AsyncIterator, Callable, Mapping
from dataclasses import dataclass

import numpy as np

from gcs_plugin.errors import LinkError
from gcs_plugin.links.base import PositionSample, VehicleLink
from mission.model import Trajectory
from mission.polyline import distance_to_polyline


class OffboardAbortedError(LinkError):
    """The offboard stream was stopped and the vehicle put into hold; `detail` says why."""


# ----------------------------------------------------------------------------- parameters
async def apply_params(link, params: Mapping[str, float],
                       timeout_s: float = 10.0) -> dict[str, float]:
    """Set `params` on the vehicle; return the values they had before (to restore later).

    `link` needs `get_param`/`set_param` (PX4Link has them). On a failure part-way, the ones
    already changed are restored before the error is raised.
    """
    previous: dict[str, float] = {}
    try:
        for name, value in params.items():
            old = await link.get_param(name, timeout_s)
            await link.set_param(name, float(value), timeout_s)
            previous[name] = old
    except LinkError:
        await restore_params(link, previous, timeout_s)
        raise
    return previous


async def restore_params(link, previous: Mapping[str, float], timeout_s: float = 10.0) -> None:
    """Put the previous values back. Every parameter is tried; the first failure is raised
    after all were tried (so one lost reply does not leave the others changed)."""
    first_error: LinkError | None = None
    for name, value in previous.items():
        try:
            await link.set_param(name, value, timeout_s)
        except LinkError as exc:
            first_error = first_error or exc
    if first_error is not None:
        raise first_error


@contextlib.asynccontextmanager
async def tuned_params(link, params: Mapping[str, float],
                       timeout_s: float = 10.0) -> AsyncIterator[dict[str, float]]:
    """Set `params` for the duration of the block and restore the previous values after it,
    also when the block fails. Yields the previous values."""
    previous = await apply_params(link, params, timeout_s)
    try:
        yield dict(previous)
    finally:
        await restore_params(link, previous, timeout_s)


# ----------------------------------------------------------------------------- corridor
class Corridor:
    """A tube of radius `corridor_m` around the planned path `path_enu_m` (N, 3)."""

    def __init__(self, path_enu_m: np.ndarray, corridor_m: float = 1.0) -> None:
        self.path_enu_m = np.asarray(path_enu_m, dtype=float).reshape(-1, 3)
        if len(self.path_enu_m) == 0:
            raise ValueError("corridor needs a planned path with at least one point")
        self.corridor_m = float(corridor_m)

    def distance_m(self, pos_enu_m) -> float:
        p = np.asarray(pos_enu_m, dtype=float).reshape(1, 3)
        return float(distance_to_polyline(p, self.path_enu_m)[0])

    def check(self, sample: PositionSample) -> float | None:
        """Metres outside the corridor (> 0 is a breach), None when inside or position unknown."""
        if sample.pos_enu_m is None:
            return None
        outside = self.distance_m(sample.pos_enu_m) - self.corridor_m
        return outside if outside > 0 else None


# ----------------------------------------------------------------------------- offboard
@dataclass(frozen=True)
class Schedule:
    """Setpoints at times `t_s` (s from the schedule start): ENU position/velocity/acceleration,
    and the light state at each setpoint (`light_on`, None = the schedule commands no light)."""

    t_s: np.ndarray
    pos_enu_m: np.ndarray
    vel_enu_m_s: np.ndarray
    acc_enu_m_s2: np.ndarray
    light_on: np.ndarray | None = None

    @classmethod
    def of(cls, s, *, with_light: bool = True) -> Schedule:
        """Adopt any object with those arrays (e.g. mission.setpoints.SetpointSchedule)."""
        light = getattr(s, "light_on", None) if with_light else None
        return cls(np.asarray(s.t_s, float), np.asarray(s.pos_enu_m, float).reshape(-1, 3),
                   np.asarray(s.vel_enu_m_s, float).reshape(-1, 3),
                   np.asarray(s.acc_enu_m_s2, float).reshape(-1, 3),
                   None if light is None else np.asarray(light, dtype=bool).reshape(-1))

    def light_events(self) -> list[tuple[float, bool]]:
        """(t_s from the schedule start, on) at every change of the light, the first setpoint's
        state included when it is on; [] when the schedule commands no light."""
        if self.light_on is None or len(self.light_on) == 0:
            return []
        lo, t0 = self.light_on, float(self.t_s[0])
        out = [(0.0, True)] if lo[0] else []
        for i in np.flatnonzero(lo[1:] != lo[:-1]) + 1:
            out.append((float(self.t_s[i]) - t0, bool(lo[i])))
        return out

    def at(self, t: float) -> tuple[tuple, tuple, tuple]:
        """Linear interpolation of the schedule at time t (clamped to its ends)."""
        ts = self.t_s
        if t <= ts[0]:
            i, f = 0, 0.0
        elif t >= ts[-1]:
            i, f = len(ts) - 1, 0.0
        else:
            i = int(np.searchsorted(ts, t, side="right") - 1)
            f = (t - ts[i]) / (ts[i + 1] - ts[i])
        j = min(i + 1, len(ts) - 1)

        def lerp(a: np.ndarray) -> tuple:
            return tuple(float(x) for x in a[i] + f * (a[j] - a[i]))

        return lerp(self.pos_enu_m), lerp(self.vel_enu_m_s), lerp(self.acc_enu_m_s2)


@dataclass(frozen=True)
class StreamReport:
    """What a stream achieved: setpoints sent, achieved rate, the worst lateness, the start."""

    sent: int
    rate_hz: float
    max_late_s: float
    started_unix_s: float
    finished_unix_s: float
    light_lead_s: float = 0.0
    #: (Unix s sent, on, error or "") for every light command of the stream
    light_commands: tuple[tuple[float, bool, str], ...] = ()


#: after a schedule that ends in a hold, its last point is streamed this long (at rest) before
#: the light goes off and the hold: PX4 trails its setpoints by ~0.3 s of motion (its attitude
#: and velocity loops; tests/px4), so at the schedule's end it is still a few cm short of the
#: stroke's end — holding then would leave that last bit unpainted where it stops
END_SETTLE_S = 1.0


class OffboardStreamer:
    """Streams a schedule to one link in OFFBOARD; see the module docstring for the rules."""

    def __init__(
        self,
        link: VehicleLink,
        *,
        rate_hz: float = 20.0,
        pre_stream_s: float = 1.0,
        max_late_s: float = 0.5,
        link_timeout_s: float = 1.5,
        corridor: Corridor | None = None,
        lights: bool = True,
        stop: asyncio.Event | None = None,
        clock: Callable[[], float] = time.time,
    ) -> None:
        if not 1.0 <= rate_hz <= 100.0:
            raise ValueError(f"offboard rate {rate_hz} Hz outside 1..100 Hz")
        self.link = link
        self.rate_hz = rate_hz
        self.pre_stream_s = pre_stream_s
        self.max_late_s = max_late_s
        self.link_timeout_s = link_timeout_s
        self.corridor = corridor
        self.lights = lights          # command the schedule's light changes (set_light)
        self.stop = stop              # set by a swarm-wide guard: end the stream, vehicle held
        self._clock = clock
        self._last_position: PositionSample | None = None
        self._last_heard_s: float | None = None

    async def _watch_positions(self) -> None:
        async for p in self.link.positions():
            self._last_position = p
            self._last_heard_s = self._clock()

    async def fly_trajectory(self, trajectory: Trajectory, start_timeout_s: float = 10.0,
                             max_acc_m_s2: float = 2.0) -> StreamReport:
        """Fly a Trajectory: a feasible schedule from mission.setpoints, then `fly`."""
        from mission.setpoints import offboard_setpoints  # the mission engineer's module

        sched = offboard_setpoints(trajectory, rate_hz=self.rate_hz, max_acc_m_s2=max_acc_m_s2)
        return await self.fly(Schedule.of(sched), start_timeout_s=start_timeout_s)

    async def fly(self, schedule: Schedule, *, start_at_unix_s: float | None = None,
                  start_timeout_s: float = 10.0, hold_at_end: bool = True) -> StreamReport:
        """Pre-stream, switch to OFFBOARD, stream the schedule, then hold at its end.

        Raises `OffboardAbortedError` (after commanding hold) on link trouble, a missed rate or a
        corridor breach.
        """
        watcher = asyncio.create_task(self._watch_positions())
        events = schedule.light_events() if self.lights else []
        lights = LightSwitcher(self.link, events, self._clock) if events else None
        try:
            if lights is not None:
                await lights.measure_lead()         # the light starts off
            pre_sent = await self._pre_stream(schedule, start_timeout_s, start_at_unix_s)
            sent, worst_late, t0, t1 = await self._stream(schedule, lights)
            sent += pre_sent
            if hold_at_end:
                sent += await self._settle(schedule)
            if lights is not None:
                await lights.finish()
            if hold_at_end:
                await self.link.hold()
            return StreamReport(sent, sent / max(t1 - t0 + self.pre_stream_s, 1e-9), worst_late,
                                t0, t1, lights.lead_s if lights else 0.0,
                                tuple(lights.commands) if lights else ())
        finally:
            watcher.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await watcher
            if lights is not None and not lights.finished:
                await lights.abort()

    async def _pre_stream(self, schedule: Schedule, start_timeout_s: float,
                          start_at_unix_s: float | None) -> int:
        """The first setpoint for `pre_stream_s`, the switch to OFFBOARD, then the first setpoint
        on until `start_at_unix_s` (a live guard's stop aborts the wait); the setpoints sent."""
        p0, _, _ = schedule.at(float(schedule.t_s[0]))
        zero = (0.0, 0.0, 0.0)
        period = 1.0 / self.rate_hz
        sent = 0
        t_pre_end = self._clock() + self.pre_stream_s
        while self._clock() < t_pre_end:
            await self._send(p0, zero, zero)
            sent += 1
            await asyncio.sleep(period)
        await self.link.start_offboard(start_timeout_s)
        if start_at_unix_s is not None:
            while self._clock() < start_at_unix_s:
                if self.stop is not None and self.stop.is_set():
                    await self._abort("the swarm was held by the live guard")
                await self._send(p0, zero, zero)
                sent += 1
                await asyncio.sleep(min(period, max(0.0, start_at_unix_s - self._clock())))
        return sent

    async def _stream(self, schedule: Schedule,
                      lights: LightSwitcher | None) -> tuple[int, float, float, float]:
        """The schedule on the clock at `rate_hz`, the health checked before every setpoint and
        the light changes started when due; (setpoints sent, worst lateness s, start, end)."""
        period = 1.0 / self.rate_hz
        sent, worst_late = 0, 0.0
        t0 = self._clock()
        self._last_heard_s = self._last_heard_s or t0
        duration = float(schedule.t_s[-1] - schedule.t_s[0])
        k = 0
        while True:
            now = self._clock()
            worst_late = max(worst_late, await self._check_health(now, t0 + k * period))
            t_rel = min(now - t0, duration)
            pos, vel, acc = schedule.at(float(schedule.t_s[0]) + t_rel)
            await self._send(pos, vel, acc)
            sent += 1
            if lights is not None:
                lights.due(t_rel)
            if now - t0 >= duration:
                break
            k += 1
            await asyncio.sleep(max(0.0, t0 + k * period - self._clock()))
        return sent, worst_late, t0, self._clock()

    async def _settle(self, schedule: Schedule) -> int:
        """The schedule's last point at rest for END_SETTLE_S (stop, telemetry and corridor
        still watched); the setpoints sent."""
        end, _, _ = schedule.at(float(schedule.t_s[-1]))
        zero = (0.0, 0.0, 0.0)
        period = 1.0 / self.rate_hz
        sent, t_end = 0, self._clock()
        while self._clock() - t_end < END_SETTLE_S:
            await self._check_health(self._clock(), self._clock())
            await self._send(end, zero, zero)
            sent += 1
            await asyncio.sleep(period)
        return sent

    async def _check_health(self, now: float, due: float) -> float:
        """Abort on a late loop, silent telemetry or a corridor breach; returns the lateness."""
        if self.stop is not None and self.stop.is_set():
            await self._abort("the swarm was held by the live guard")
        late = now - due
        if late > self.max_late_s:
            await self._abort(f"stream fell {late:.2f} s behind its {self.rate_hz:g} Hz "
                              "schedule")
        if now - (self._last_heard_s or now) > self.link_timeout_s:
            await self._abort(f"no telemetry for {now - self._last_heard_s:.1f} s")
        await self._check_corridor()
        return late

    async def _check_corridor(self) -> None:
        if self.corridor is None or self._last_position is None:
            return
        outside = self.corridor.check(self._last_position)
        if outside is not None:
            await self._abort(f"left its corridor by {outside:.2f} m")

    async def _send(self, pos, vel, acc) -> None:
        try:
            await self.link.set_position_setpoint(pos, vel, acc)
        except LinkError as exc:
            await self._abort(f"setpoint send failed: {exc.detail}")

    async def _abort(self, why: str) -> None:
        with contextlib.suppress(LinkError):
            await self.link.hold()
        raise OffboardAbortedError(self.link.name, "offboard stream",
                                   f"{why}; vehicle put into hold")


class LightSwitcher:
    """Sends a schedule's light changes to a link on the stream's clock, each `lead_s` early —
    half the measured command round trip, so the light changes when the vehicle is at the
    planned point — without holding up the setpoint loop (each command is its own task).
    Every command is recorded (`commands`); a failed one is recorded, not fatal: the flight
    record shows the light the vehicle reported."""

    MAX_LEAD_S = 0.5

    def __init__(self, link: VehicleLink, events: list[tuple[float, bool]],
                 clock: Callable[[], float]) -> None:
        self.link, self.events, self._clock = link, events, clock
        self.lead_s = 0.0
        self.commands: list[tuple[float, bool, str]] = []
        self.finished = False
        self._next = 0
        self._tasks: list[asyncio.Task] = []

    async def _send(self, on: bool) -> None:
        t = self._clock()
        try:
            await self.link.set_light(on)
            self.commands.append((t, on, ""))
        except LinkError as exc:
            self.commands.append((t, on, str(exc)))

    async def measure_lead(self) -> float:
        """Switch the light off and time the command's round trip: lead = half of it."""
        t = self._clock()
        await self._send(False)
        self.lead_s = min(max(0.0, (self._clock() - t) / 2.0), self.MAX_LEAD_S)
        return self.lead_s

    def due(self, t_rel_s: float) -> None:
        """Start the commands due by `t_rel_s` (s from the schedule start)."""
        while self._next < len(self.events) and \
                self.events[self._next][0] - self.lead_s <= t_rel_s:
            on = self.events[self._next][1]
            self._tasks.append(asyncio.create_task(self._send(on)))
            self._next += 1

    async def finish(self) -> None:
        """Wait for the commands in flight, then make sure the light ends off."""
        await asyncio.gather(*self._tasks)
        self.finished = True
        if self.events and self.events[-1][1]:     # the schedule ends lit: switch it off
            await self._send(False)

    async def abort(self) -> None:
        """The stream stopped early: cancel what is pending and switch the light off."""
        for t in self._tasks:
            t.cancel()
        await asyncio.gather(*self._tasks, return_exceptions=True)
        self.finished = True
        with contextlib.suppress(LinkError, TimeoutError):
            async with asyncio.timeout(5.0):
                await self._send(False)
