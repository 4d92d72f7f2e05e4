"""SwarmController against five / three simulated vehicles: concurrent flight, start spread,
drop-out policy with reconnection, land all. Real MAVSDK over UDP loopback, free ports."""

from __future__ import annotations

import dataclasses

import pytest

from gcs_plugin.swarm.fleet import DropoutPolicy, FlightState, SwarmController
from tests.gcs_plugin.sim_helpers import async_test, sim_links, waypoint_items

pytestmark = pytest.mark.timeout(120)

SQUARE = [(0, 0, 4), (3, 0, 4), (3, 3, 4), (0, 3, 4), (0, 0, 4)]
LONG = [(0, 0, 4), (3, 0, 4), (3, 3, 4), (0, 3, 4), (0, 0, 4), (3, 0, 4), (3, 3, 4), (0, 3, 4),
        (0, 0, 4), (3, 0, 4), (3, 3, 4), (0, 3, 4), (0, 0, 4)]


async def _missions(links, points, **kw):
    return {link.name: waypoint_items(await link.home(), points, **kw) for link in links}


def _cut_link(fleet, index: int, t0_s: float, t1_s: float) -> None:
    """Open an outage window (vehicle time) on one simulated vehicle's link, both directions.

    Fault specs are fixed when the fleet starts; the window here depends on when the mission
    started, so it is set on the running vehicle's link filter.
    """
    filt = fleet.vehicles[index].transport._filter
    filt.faults = dataclasses.replace(filt.faults, outages_s=((t0_s, t1_s),))


@async_test
async def test_five_vehicles_fly_concurrently_start_together_and_land():
    async with sim_links(5, speedup=5.0, spacing_m=8.0) as (fleet, links):
        swarm = SwarmController(links)
        up = await swarm.upload_all(await _missions(links, SQUARE))
        assert all(r.ok for r in up.values()), up
        assert all(r.ok for r in (await swarm.arm_all()).values())
        report = await swarm.start_all(lead_s=0.5)
        assert all(r.ok for r in report.results.values()), report.results
        assert len(report.acked_unix_s) == 5
        # One event loop fires every start at the agreed instant: sent within a few ms.
        assert report.sent_spread_s < 0.05, report.sent_unix_s
        assert report.ack_spread_s < 0.25, report.acked_unix_s
        tracks = await swarm.monitor(timeout_s=60.0)
        for name, tr in tracks.items():
            assert tr.state is FlightState.FINISHED, (name, tr.state, tr.reason)
            assert tr.items_reached == len(SQUARE) + 1
        # Every simulated vehicle flew its whole mission.
        assert all(v.autopilot.mission_finished for v in fleet.vehicles)
        res = await swarm.land_all()
        assert all(r.ok for r in res.values())
        landed = await fleet.run_until(lambda: all(not v.autopilot.armed for v in fleet.vehicles),
                                       timeout_s=30.0)
        assert landed, [v.autopilot.alt_rel_home_m for v in fleet.vehicles]


async def _fly_with_cut(policy: DropoutPolicy):
    async with sim_links(3, speedup=5.0, spacing_m=8.0) as (fleet, links):
        swarm = SwarmController(links, policy=policy, dropout_after_s=1.5)
        assert all(r.ok for r in (await swarm.upload_all(await _missions(links, LONG))).values())
        assert all(r.ok for r in (await swarm.arm_all()).values())
        await swarm.start_all(lead_s=0.3)
        t = fleet.t_s
        _cut_link(fleet, 1, t + 6.0, t + 18.0)  # vehicle 2, 12 s vehicle time (< DLL timeout)
        tracks = await swarm.monitor(timeout_s=90.0, reconnect_grace_s=15.0)
        return fleet, tracks


@async_test
async def test_link_cut_hold_all_holds_the_others_and_reconnects():
    fleet, tracks = await _fly_with_cut(DropoutPolicy.HOLD_ALL)
    cut = tracks["px4:2"]
    assert cut.reconnects >= 1, cut.events
    assert any("dropped out" in e for e in cut.events)
    for name in ("px4:1", "px4:3"):
        assert tracks[name].state is FlightState.HELD, (name, tracks[name].state)
        assert "px4:2 dropped out" in tracks[name].reason
    # The others really hold (PX4 AUTO.LOITER) and did not finish their missions.
    modes = [fleet.vehicles[i].autopilot.mode.name for i in (0, 2)]
    assert modes == ["AUTO_LOITER", "AUTO_LOITER"]
    assert not fleet.vehicles[0].autopilot.mission_finished


@async_test
async def test_link_cut_continue_lets_the_others_finish():
    _fleet, tracks = await _fly_with_cut(DropoutPolicy.CONTINUE)
    for name in ("px4:1", "px4:3"):
        assert tracks[name].state is FlightState.FINISHED, (name, tracks[name].state)
    cut = tracks["px4:2"]
    assert cut.reconnects >= 1
    assert cut.state is FlightState.FINISHED, (cut.state, cut.events)


@async_test
async def test_link_cut_return_all_sends_the_others_home():
    fleet, tracks = await _fly_with_cut(DropoutPolicy.RETURN_ALL)
    for name in ("px4:1", "px4:3"):
        assert tracks[name].state is FlightState.RETURNING, (name, tracks[name].state)
    modes = {fleet.vehicles[i].autopilot.mode.name for i in (0, 2)}
    assert modes <= {"AUTO_RTL", "AUTO_LAND"}, modes
