"""The lockstep releaser (`gcs_plugin.swarm.sync_release`): two simulated vehicles over MAVLink
held at their release points until both are there (judged from the vehicles' own true
positions), and the rules that trip the swarm-wide hold (fake links fed by the test)."""

from __future__ import annotations

import asyncio
from dataclasses import replace

import numpy as np
import pymap3d
import pytest

from gcs_plugin.errors import LinkError
from gcs_plugin.links.base import MissionProgress, PositionSample
from gcs_plugin.swarm.sync_release import SyncReleaser
from mission.sync_points import RELEASE_HOLD_S
from tests.gcs_plugin.sim_helpers import async_test, sim_links, waypoint_items

pytestmark = pytest.mark.timeout(180)


def _ned(v) -> np.ndarray:
    n, e, d = (float(x) for x in v.autopilot.true_pos_ned_m)
    return np.array([e, n, -d])


@async_test
async def test_the_first_vehicle_waits_at_its_release_point_until_the_other_is_at_its_own():
    async with sim_links(2, speedup=2.0, spacing_m=10.0) as (fleet, links):
        homes = [await link.home() for link in links]
        # vehicle 1 reaches its release point (2 m east) long before vehicle 2 (12 m east)
        far = {0: 2.0, 1: 12.0}
        missions, points = {}, {}
        for i, (link, home) in enumerate(zip(links, homes, strict=True)):
            items = waypoint_items(home, [(0, 0, 4), (far[i], 0, 4), (far[i] + 3, 0, 4)],
                                   speed_m_s=2.0)
            items[2] = replace(items[2], param1=RELEASE_HOLD_S)     # the release point
            missions[link.name] = items
            lat, lon, alt = pymap3d.enu2geodetic(far[i], 0, 4, home.lat_deg, home.lon_deg,
                                                 home.alt_amsl_m)
            points[link.name] = [(float(lat), float(lon), float(alt))]
        for link in links:
            await link.upload_mission(missions[link.name])
            await link.arm()
        trips: list[str] = []

        async def trip(why: str) -> None:
            trips.append(why)

        rel = SyncReleaser({x.name: x for x in links}, {x.name: x.system_id for x in links},
                           {x.name: [2] for x in links}, points, [0.3], trip)
        task = asyncio.create_task(rel.run())
        trace: list[tuple[np.ndarray, np.ndarray]] = []
        try:
            for link in links:
                await link.start_mission()
            async with asyncio.timeout(120):
                while True:
                    trace.append((_ned(fleet.vehicles[0]), _ned(fleet.vehicles[1])))
                    if trace[-1][0][0] > far[0] + 2.0 and trace[-1][1][0] > far[1] + 2.0:
                        break
                    await asyncio.sleep(0.05)
        finally:
            task.cancel()
            await asyncio.gather(task, return_exceptions=True)
        assert trips == [] and len(rel.releases) == 1
        # vehicle 1 did not go on past its release point before vehicle 2 came within the
        # radius of its own (true positions, from the simulator)
        left = next(k for k, (a, _) in enumerate(trace) if a[0] > far[0] + 0.15)
        b_at_release = trace[left][1]
        assert np.linalg.norm(b_at_release - np.array([far[1], 0, 4])) <= 0.3 + 0.25
        waited = [k for k, (a, _) in enumerate(trace[:left])
                  if np.linalg.norm(a - np.array([far[0], 0, 4])) <= 0.3]
        assert len(waited) * 0.05 > 1.0      # it stood there for a while
        assert rel.releases[0]["waited_s"] > 1.0


class _Fake:
    """A link fed by the test: positions, mission progress, and the releases it is sent."""

    def __init__(self, name: str, fail: int = 0) -> None:
        self.name, self.fail = name, fail        # the first `fail` releases get no answer
        self.pos, self.prog = asyncio.Queue(), asyncio.Queue()
        self.sent: list[int] = []

    async def positions(self):
        while True:
            yield await self.pos.get()

    async def mission_progress(self):
        while True:
            yield await self.prog.get()

    async def set_mission_current(self, seq: int, timeout_s: float = 3.0) -> None:
        if self.fail > 0:
            self.fail -= 1
            raise LinkError(self.name, "set_mission_current", "no answer")
        self.sent.append(seq)

    def at(self, lat: float, current: int) -> None:
        self.pos.put_nowait(PositionSample(0.0, lat, 8.0, 500.0, 10.0, None))
        self.prog.put_nowait(MissionProgress(0.0, current, 20))


async def _run(links: dict, points: dict, can_release=None):
    trips: list[str] = []

    async def trip(why: str) -> None:
        trips.append(why)

    rel = SyncReleaser(links, {"a": 1, "b": 2}, {n: [4, 9] for n in links}, points, [0.3, 0.3],
                       trip, can_release=can_release)
    return rel, asyncio.create_task(rel.run()), trips


_P = {"a": [(47.0, 8.0, 500.0), (47.00001, 8.0, 500.0)],
      "b": [(47.0001, 8.0, 500.0), (47.00011, 8.0, 500.0)]}


@async_test
async def test_release_only_when_all_are_there_and_flying_and_trip_on_leaving_unreleased():
    a, b = _Fake("a"), _Fake("b")
    flying = {"a": True, "b": False}
    rel, task, trips = await _run({"a": a, "b": b}, _P, lambda n: flying[n])
    try:
        a.at(47.0, 4)
        b.at(47.0001 + 5e-6, 4)          # 0.56 m from its point: not there yet
        await asyncio.sleep(0.02)
        assert a.sent == b.sent == []
        b.at(47.0001 + 1e-6, 4)          # 0.11 m: there, but b is not flying (e.g. held)
        await asyncio.sleep(0.02)
        assert a.sent == b.sent == []
        flying["b"] = True
        a.at(47.0, 4)
        await asyncio.sleep(0.02)
        assert a.sent == [5] and b.sent == [5] and rel.k == 1 and trips == []
        a.at(47.00001, 5)
        a.prog.put_nowait(MissionProgress(0.0, 10, 20))   # a moves on past point 2 unreleased
        await asyncio.sleep(0.02)
        assert len(trips) == 1 and "vehicle 1 moved on from release point 2" in trips[0]
    finally:
        task.cancel()
        await asyncio.gather(task, return_exceptions=True)


@async_test
async def test_a_release_that_fails_for_one_vehicle_trips_the_hold():
    a, b = _Fake("a"), _Fake("b", fail=99)
    rel, task, trips = await _run({"a": a, "b": b}, _P)
    try:
        a.at(47.0, 4)
        b.at(47.0001, 4)
        await asyncio.sleep(0.02)
        assert a.sent == [5]
        assert len(trips) == 1
        assert "vehicle 2 was not released from release point 1 (4 attempts)" in trips[0]
        assert rel.releases[0]["resent"] == [2]
        assert rel.to_json()["tripped"] == trips[0]
    finally:
        task.cancel()
        await asyncio.gather(task, return_exceptions=True)


@async_test
async def test_a_release_without_answer_is_sent_again():
    a, b = _Fake("a"), _Fake("b", fail=1)
    rel, task, trips = await _run({"a": a, "b": b}, _P)
    try:
        a.at(47.0, 4)
        b.at(47.0001, 4)
        await asyncio.sleep(0.02)
        assert a.sent == [5] and b.sent == [5] and trips == []
        assert rel.releases[0]["resent"] == [2] and rel.k == 1
    finally:
        task.cancel()
        await asyncio.gather(task, return_exceptions=True)
