"""Watching the missions of a started swarm to their end (`MissionMonitor`, what
`SwarmController.monitor` runs): progress, corridor breaches, drop-outs and their policy, the
battery in flight, a vehicle that never took off, the timeout.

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

Mid-flight battery (`battery_floor_frac=...`): a vehicle whose reported charge falls below the
floor (`dronepaint fly`: the battery reserve) while flying is sent home
(`low_battery_verb="return"`) or down (`"land"`) — state `LOW_BATTERY`, recorded in its events —
and the others follow the policy as for a drop-out. A charge reported as unknown is not acted on.
"""

from __future__ import annotations

import asyncio
from collections.abc import Callable, Mapping, Sequence
from typing import TYPE_CHECKING

from gcs_plugin.errors import UsageError
from gcs_plugin.swarm.tracks import CorridorCheck, DropoutPolicy, FlightState, VehicleTrack

if TYPE_CHECKING:
    from gcs_plugin.swarm.fleet import SwarmController


class MissionMonitor:
    """One watch of the named vehicles' missions; see `SwarmController.monitor` for the rules.

    Reads the swarm's links, tracks, policy and drop-out time as they are when it needs them,
    and commands vehicles through `SwarmController.command`."""

    def __init__(
        self,
        swarm: SwarmController,
        clock: Callable[[], float],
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
    ) -> None:
        if low_battery_verb not in ("return", "land"):
            raise UsageError(f"low_battery_verb must be 'return' or 'land', "
                             f"not {low_battery_verb!r}")
        self.swarm = swarm
        self._clock = clock
        self.selected = list(names) if names is not None else list(swarm.links)
        self.corridors = corridors or {}
        self.timeout_s = timeout_s
        self.reconnect_grace_s = reconnect_grace_s
        self.disarm_grace_s = disarm_grace_s
        self.on_update = on_update
        self.poll_s = poll_s
        self.battery_floor_frac = battery_floor_frac
        self.low_battery_verb = low_battery_verb
        self.actions: list[asyncio.Task] = []   # commands and policies started on the way

    async def run(self) -> dict[str, VehicleTrack]:
        """Watch until every vehicle is settled (or the timeout); each vehicle's track."""
        tracks = self.swarm.tracks
        now = self._clock()
        for name in self.selected:
            tr = tracks.setdefault(name, VehicleTrack(name))
            tr.state = FlightState.FLYING
            tr.started_s = tr.started_s or now
            tr.last_heard_s = now
        done = asyncio.Event()
        tasks = []
        try:
            async with asyncio.TaskGroup() as tg:
                for name in self.selected:
                    tasks += [tg.create_task(self._on_positions(name)),
                              tg.create_task(self._on_progress(name)),
                              tg.create_task(self._on_status(name))]
                    if self.battery_floor_frac is not None:
                        tasks.append(tg.create_task(self._on_battery(name)))
                tasks.append(tg.create_task(self._supervise(done)))
                await done.wait()
                for t in tasks:
                    t.cancel()
        finally:
            for t in tasks:
                t.cancel()
        if self.actions:
            await asyncio.gather(*self.actions)
        return {n: tracks[n] for n in self.selected}

    def _changed(self, tr: VehicleTrack) -> None:
        if self.on_update is not None:
            self.on_update(tr)

    def _act(self, name: str, verb: str) -> None:
        self.actions.append(asyncio.create_task(self.swarm.command(name, verb)))

    async def _on_positions(self, name: str) -> None:
        tr, check = self.swarm.tracks[name], self.corridors.get(name)
        async for p in self.swarm.links[name].positions():
            tr.last_position = p
            tr.last_heard_s = self._clock()
            if tr.state is FlightState.DROPPED:
                tr.state = FlightState.FLYING if self.swarm.policy is DropoutPolicy.CONTINUE \
                    else FlightState.HELD
                tr.reconnects += 1
                tr.events.append(f"reconnected at {tr.last_heard_s:.1f}")
                if tr.state is FlightState.HELD:
                    self._act(name, "hold")
                self._changed(tr)
            if check is not None and tr.state is FlightState.FLYING:
                outside_m = check(p)
                if outside_m is not None and outside_m > 0:
                    tr.state = FlightState.CORRIDOR
                    tr.reason = f"left its corridor by {outside_m:.2f} m at t={p.t_s:.1f}"
                    tr.events.append(tr.reason)
                    self._act(name, "hold")
                    self._changed(tr)
            self._changed(tr)

    async def _on_progress(self, name: str) -> None:
        tr = self.swarm.tracks[name]
        async for pr in self.swarm.links[name].mission_progress():
            tr.progress = pr
            tr.last_heard_s = self._clock()
            tr.progress_times.setdefault(pr.current, tr.last_heard_s)
            tr.items_reached = max(tr.items_reached, min(pr.current, pr.total))
            if pr.total > 0 and pr.current >= pr.total and tr.state is FlightState.FLYING:
                self._finish(tr)
            self._changed(tr)

    async def _on_status(self, name: str) -> None:
        tr = self.swarm.tracks[name]
        async for st in self.swarm.links[name].statuses():
            tr.status = st
            tr.was_in_air = tr.was_in_air or st.in_air
            if (tr.was_in_air and not st.in_air and not st.armed
                    and tr.state is FlightState.FLYING):
                self._finish(tr)
            elif (not tr.was_in_air and not st.armed and tr.state is FlightState.FLYING
                  and self._clock() - (tr.started_s or self._clock()) > self.disarm_grace_s):
                tr.state = FlightState.FAILED
                tr.reason = ("disarmed on the ground without taking off (PX4 disarms "
                             "an armed vehicle that does not take off: COM_DISARM_PRFLT)")
                tr.events.append(tr.reason)
            self._changed(tr)

    async def _on_battery(self, name: str) -> None:
        tr, floor = self.swarm.tracks[name], self.battery_floor_frac
        async for b in self.swarm.links[name].batteries():
            tr.battery_frac = b.remaining_frac
            if (floor is None or b.remaining_frac is None
                    or b.remaining_frac >= floor
                    or tr.state is not FlightState.FLYING):
                continue
            tr.state = FlightState.LOW_BATTERY
            tr.reason = (f"battery {b.remaining_frac:.0%} below the reserve "
                         f"{floor:.0%} at {self._clock():.1f}: "
                         f"{self.low_battery_verb}")
            tr.events.append(tr.reason)
            self._act(name, self.low_battery_verb)
            self.actions.append(asyncio.create_task(
                self._apply_policy(name, why="low battery")))
            self._changed(tr)

    async def _supervise(self, done: asyncio.Event) -> None:
        t_end = self._clock() + self.timeout_s
        tracks = self.swarm.tracks
        while True:
            now = self._clock()
            await self._mark_dropouts(now)
            if all(self._settled(tracks[n], now) for n in self.selected):
                break
            if now > t_end:
                for n in self.selected:
                    tr = tracks[n]
                    if tr.state is FlightState.FLYING:
                        tr.state = FlightState.TIMEOUT
                        tr.reason = f"mission not finished within {self.timeout_s:g} s"
                        self._changed(tr)
                break
            await asyncio.sleep(self.poll_s)
        done.set()

    async def _mark_dropouts(self, now: float) -> None:
        """A flying or held vehicle silent for the drop-out time is DROPPED; the policy follows."""
        for name in self.selected:
            tr = self.swarm.tracks[name]
            silent = now - (tr.last_heard_s or now)
            if tr.state is not FlightState.DROPPED and silent > self.swarm.dropout_after_s \
                    and tr.state in (FlightState.FLYING, FlightState.HELD):
                tr.state = FlightState.DROPPED
                tr.dropped_at_s = now
                tr.reason = f"no telemetry for {silent:.1f} s"
                tr.events.append(f"dropped out at {now:.1f}: {tr.reason}")
                self._changed(tr)
                await self._apply_policy(name)

    def _finish(self, tr: VehicleTrack) -> None:
        tr.state = FlightState.FINISHED
        tr.finished_s = self._clock()
        if tr.progress is not None:
            tr.items_reached = tr.progress.total
        tr.events.append(f"finished at {tr.finished_s:.1f}")

    def _settled(self, tr: VehicleTrack, now: float) -> bool:
        if tr.state is FlightState.FLYING:
            return False
        if tr.state is FlightState.DROPPED:
            return now - (tr.dropped_at_s or now) > self.reconnect_grace_s
        return True

    async def _apply_policy(self, dropped: str, why: str = "dropped out") -> None:
        policy = self.swarm.policy
        if policy is DropoutPolicy.CONTINUE:
            return
        others = [n for n in self.selected if n != dropped
                  and self.swarm.tracks[n].state is FlightState.FLYING]
        verb = "hold" if policy is DropoutPolicy.HOLD_ALL else "return"
        state = FlightState.HELD if verb == "hold" else FlightState.RETURNING
        for n in others:
            tr = self.swarm.tracks[n]
            tr.state = state
            tr.reason = f"{policy.value}: {dropped} {why}"
            tr.events.append(tr.reason)
        await asyncio.gather(*(self.swarm.command(n, verb) for n in others))
