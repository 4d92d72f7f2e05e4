"""The swarm-wide live guards (`gcs_plugin.swarm.separation_guard`): real simulated vehicles over
MAVLink for the separation guard (judged from the vehicles' own state), an injected clock for the
schedule guard's arithmetic."""

from __future__ import annotations

import asyncio

import pytest

from gcs_plugin.links.base import MissionProgress
from gcs_plugin.swarm.fleet import FlightState, SwarmController, VehicleTrack
from gcs_plugin.swarm.separation_guard import ScheduleGuard, SeparationGuard
from tests.gcs_plugin.sim_helpers import async_test, sim_links

pytestmark = pytest.mark.timeout(120)


@async_test
async def test_two_vehicles_closing_below_the_limit_hold_the_whole_swarm():
    # homes 2 m apart; a 3 m minimum less 0.3 m buffer: as soon as one is airborne, trip
    async with sim_links(2, speedup=2.0, spacing_m=2.0) as (fleet, links):
        swarm = SwarmController(links)
        names = [link.name for link in links]
        for n in names:
            swarm.tracks[n] = VehicleTrack(n)
            swarm.tracks[n].state = FlightState.FLYING
        reasons: list[str] = []

        async def trip(why: str) -> None:
            reasons.append(why)
            await swarm.hold_everyone(names, why)

        guard = SeparationGuard({x.name: x for x in links}, {x.name: x.system_id for x in links},
                                3.0, 0.3, trip, rate_hz=10.0)
        task = asyncio.create_task(guard.run())
        try:
            await links[0].arm()
            await links[0].takeoff(3.0)
            async with asyncio.timeout(60):
                while not reasons:
                    await asyncio.sleep(0.05)
        finally:
            task.cancel()
            await asyncio.gather(task, return_exceptions=True)
        assert len(reasons) == 1 and "vehicles 1 and 2 closed to" in reasons[0]
        assert guard.closest_m == pytest.approx(2.0, abs=0.6)
        assert all(swarm.tracks[n].state is FlightState.HELD for n in names)
        # the vehicle itself says it is holding (its autopilot state, not our bookkeeping)
        async with asyncio.timeout(10):
            while fleet.vehicles[0].autopilot.mode.name not in ("AUTO_LOITER",):
                await asyncio.sleep(0.05)


class _Progress:
    """A link with only a mission-progress stream, fed by the test."""

    def __init__(self, name: str) -> None:
        self.name, self.q = name, asyncio.Queue()

    async def mission_progress(self):
        while True:
            yield await self.q.get()


@async_test
async def test_schedule_guard_trips_only_when_provably_out_of_the_verified_timing():
    a, b = _Progress("a"), _Progress("b")
    planned = {"a": {2: 10.0, 4: 20.0, 6: 30.0}, "b": {2: 10.0, 4: 20.0, 6: 30.0}}
    trips: list[str] = []

    async def trip(why: str) -> None:
        trips.append(why)

    g = ScheduleGuard({"a": a, "b": b}, {"a": 1, "b": 2}, planned, 3.0, trip)
    task = asyncio.create_task(g.run())
    try:
        # b reaches item 4 (planned 20 s) while a has not reached item 2 (planned 10 s) yet:
        # a's model time < 10, b's >= 20: 10 s apart at least, whatever the clocks
        b.q.put_nowait(MissionProgress(0.0, 3, 8))
        await asyncio.sleep(0.02)
        assert trips == []                       # b past item 2 (10 s) vs a < 10 s: 0 s
        b.q.put_nowait(MissionProgress(0.0, 5, 8))
        await asyncio.sleep(0.02)
        assert len(trips) == 1 and "vehicle 1 is more than 10.0 s behind vehicle 2" in trips[0]
    finally:
        task.cancel()
        await asyncio.gather(task, return_exceptions=True)


@async_test
async def test_schedule_guard_is_quiet_for_vehicles_in_step_between_waypoints():
    a, b = _Progress("a"), _Progress("b")
    planned = {"a": {2: 10.0, 4: 20.0}, "b": {2: 10.0, 4: 20.0}}
    trips: list[str] = []

    async def trip(why: str) -> None:
        trips.append(why)

    g = ScheduleGuard({"a": a, "b": b}, {"a": 1, "b": 2}, planned, 3.0, trip)
    task = asyncio.create_task(g.run())
    try:
        a.q.put_nowait(MissionProgress(0.0, 3, 6))   # both past item 2, neither at item 4
        b.q.put_nowait(MissionProgress(0.0, 3, 6))
        b.q.put_nowait(MissionProgress(0.0, 5, 6))   # b finishes: a has not reached 20 yet,
        await asyncio.sleep(0.02)                    # b is >= 20: at least 0 s apart
        assert trips == [] and g.worst_spread_s == pytest.approx(0.0)
    finally:
        task.cancel()
        await asyncio.gather(task, return_exceptions=True)
