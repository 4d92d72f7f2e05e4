"""The swarm as one: connect, upload, synchronized start, hold/land/RTL, and the monitor
(`swarm.monitor`: progress, drop-outs and their policy, battery in flight) run on its vehicles.

Every swarm-wide operation fans out with `asyncio.TaskGroup` and returns one `VehicleResult` per
vehicle: a vehicle's `DronePaintError` (link failure, rejection, timeout) becomes that vehicle's
result and never stops the others; any other exception is a bug and propagates. What the swarm
knows about each vehicle during a flight is in `swarm.tracks`.
"""

from __future__ import annotations

import asyncio
import time
from collections.abc import Awaitable, Callable, Mapping, Sequence
from dataclasses import dataclass

from gcs_plugin.errors import DRONEPAINT_ERRORS, LinkError, UsageError
from gcs_plugin.links.base import VehicleLink
from gcs_plugin.swarm.monitor import MissionMonitor
from gcs_plugin.swarm.tracks import CorridorCheck, DropoutPolicy, FlightState, VehicleTrack
from mission.model import MissionItem

__all__ = ["CorridorCheck", "DropoutPolicy", "FlightState", "StartReport", "SwarmController",
           "VehicleResult", "VehicleTrack"]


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
        await asyncio.gather(*(self.command(n, "hold") for n in names),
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
        """Watch the missions until every vehicle is finished, held, dropped or failed
        (`swarm.monitor.MissionMonitor`; the drop-out policy and the battery rules are there).

        A mission is finished when MAVSDK reports `current == total` (its convention for the
        last item reached) or the vehicle has landed and disarmed after flying. A vehicle whose
        corridor check reports a breach is put into hold (`CORRIDOR`). Drop-outs apply the
        policy once per drop-out to all vehicles still flying. A dropped vehicle is given
        `reconnect_grace_s` to come back before the monitor stops waiting for it. A vehicle
        still disarmed on the ground `disarm_grace_s` after its start has failed. With
        `battery_floor_frac`, a flying vehicle whose charge falls below it is sent home / down
        (`low_battery_verb` "return" or "land") and the policy applied to the others.
        """
        return await MissionMonitor(
            self, self._clock, names, timeout_s=timeout_s, corridors=corridors,
            reconnect_grace_s=reconnect_grace_s, disarm_grace_s=disarm_grace_s,
            on_update=on_update, poll_s=poll_s, battery_floor_frac=battery_floor_frac,
            low_battery_verb=low_battery_verb).run()

    async def command(self, name: str, verb: str) -> None:
        """Hold, return or land one vehicle; a link failure marks its track FAILED (not raised)."""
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
