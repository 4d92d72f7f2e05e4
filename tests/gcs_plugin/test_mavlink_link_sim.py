"""MavlinkLink (pymavlink, the link for swarms past MAVSDK's reach) against sim_harness vehicles:
real MAVLink over UDP loopback on free ports, judged from the simulated autopilot's own state."""

from __future__ import annotations

import asyncio
import contextlib
import math

import pytest

from gcs_plugin.errors import LinkError, LinkTimeout, MissionRejected
from gcs_plugin.links.base import VehicleLink
from gcs_plugin.links.mavlink_link import MavlinkLink
from gcs_plugin.links.mavlink_network import MavlinkNetwork
from gcs_plugin.links.mavlink_telemetry import UNUSED_STREAMS, px4_mode_name
from gcs_plugin.links.mavlink_transfers import decode_param, encode_int32
from gcs_plugin.swarm.fleet import SwarmController
from sim_harness.fleet import Fleet
from sim_harness.ports import free_udp_ports
from tests.gcs_plugin.sim_helpers import async_test, waypoint_items

pytestmark = pytest.mark.timeout(120)


@contextlib.asynccontextmanager
async def mavlink_links(n: int, *, speedup: float = 5.0, network: int = 0,
                        link_kw: dict | None = None, **fleet_kw):
    """A running Fleet of n vehicles on free ports and a connected, ready MavlinkLink each."""
    ports = free_udp_ports(n)
    net = MavlinkNetwork(network)
    async with Fleet(n, ports=ports, speedup=speedup, **fleet_kw) as fleet:
        links = [MavlinkLink(f"udpin://127.0.0.1:{p}", network=net, **(link_kw or {}))
                 for p in ports]
        try:
            await asyncio.gather(*(link.connect(10.0) for link in links))
            await asyncio.gather(*(link.wait_ready(20.0) for link in links))
            yield fleet, links
        finally:
            for link in links:
                await link.close()
            net.close()


def _square(size_m: float = 4.0, up_m: float = 5.0):
    return [(0, 0, up_m), (size_m, 0, up_m), (size_m, size_m, up_m), (0, size_m, up_m),
            (0, 0, up_m)]


@async_test
async def test_connect_names_streams_upload_verified_and_download():
    async with mavlink_links(2, system_ids=[4, 9]) as (fleet, links):
        assert all(isinstance(link, VehicleLink) for link in links)
        assert [link.name for link in links] == ["px4:4", "px4:9"]
        assert [link.system_id for link in links] == [4, 9]
        home = await links[0].home()
        assert home.lat_deg == pytest.approx(fleet.homes[0][0], abs=1e-7)
        items = waypoint_items(home, _square(), speed_m_s=2.0)
        await links[0].upload_mission(items)
        stored = fleet.vehicles[0].autopilot.get_items(0)
        assert [(s.command, s.x, s.y) for s in stored] == [(i.command, i.x, i.y) for i in items]
        got = await links[0].download_mission()
        assert [(i.seq, i.command, i.x, i.y) for i in got] == \
            [(i.seq, i.command, i.x, i.y) for i in items]
        assert fleet.vehicles[1].autopilot.get_items(0) == []  # the other vehicle got nothing
        # the unused streams were switched off on the vehicle, the position stream kept
        rates = fleet.vehicles[0].endpoint.stream_rates_hz
        assert not set(UNUSED_STREAMS) & set(rates)
        assert rates[33] == pytest.approx(10.0)  # GLOBAL_POSITION_INT at the telemetry rate
        pos = await asyncio.wait_for(anext(links[1].positions()), 5.0)
        assert pos.pos_enu_m is not None and abs(pos.pos_enu_m[2]) < 0.5


@async_test
async def test_a_mission_flown_to_its_end_with_progress_and_states():
    async with mavlink_links(1, speedup=10.0) as (fleet, (link,)):
        home = await link.home()
        items = waypoint_items(home, _square(), speed_m_s=3.0, land=True)
        await link.upload_mission(items)
        await link.arm()
        await link.start_mission()
        done = await link.progress_hub.wait_for(lambda p: p.current >= p.total > 0, 60.0)
        assert done.total == len(items)
        ap = fleet.vehicles[0].autopilot
        assert await fleet.run_until(lambda: not ap.armed, 30.0)
        st = link.status_hub.latest
        assert st is not None and not st.armed


@async_test
async def test_params_int_and_float_set_read_back_and_restored_on_the_vehicle():
    async with mavlink_links(1) as (fleet, (link,)):
        ap = fleet.vehicles[0].autopilot
        assert await link.get_param("PWM_MAIN_FUNC9") == 0.0
        await link.set_param("PWM_MAIN_FUNC9", 301)
        assert ap.params.get("PWM_MAIN_FUNC9") == 301
        before = await link.get_param("MPC_XY_VEL_MAX")
        await link.set_param("MPC_XY_VEL_MAX", 7.25)
        assert ap.params.get("MPC_XY_VEL_MAX") == pytest.approx(7.25)
        await link.set_param("MPC_XY_VEL_MAX", before)
        assert ap.params.get("MPC_XY_VEL_MAX") == pytest.approx(before)
        with pytest.raises(LinkTimeout, match="get_param NO_SUCH_PARAM"):
            await link.get_param("NO_SUCH_PARAM", timeout_s=1.5)


@async_test
async def test_rejected_mission_and_denied_command_are_that_vehicles_errors():
    async with mavlink_links(2, faults="2:reject_mission") as (_fleet, links):
        swarm = SwarmController(links)
        missions = {link.name: waypoint_items(await link.home(), _square()) for link in links}
        res = await swarm.upload_all(missions)
        assert res["px4:1"].ok and not res["px4:2"].ok
        assert res["px4:2"].error_type == MissionRejected.__name__
        with pytest.raises(LinkError, match="px4:2: start_mission"):
            await links[1].start_mission()  # no valid mission: PX4 refuses the mode


@async_test
async def test_upload_under_20_percent_loss_succeeds_and_verifies():
    async with mavlink_links(1, faults="1:loss=20", seed=3) as (fleet, (link,)):
        items = waypoint_items(await link.home(), _square())
        await link.upload_mission(items, timeout_s=60.0)
        assert [s.x for s in fleet.vehicles[0].autopilot.get_items(0)] == [i.x for i in items]


@async_test
async def test_connect_timeout_and_not_connected_name_the_step():
    (port,) = free_udp_ports(1)
    link = MavlinkLink(f"udpin://127.0.0.1:{port}", system_id=7)
    try:
        with pytest.raises(LinkTimeout, match=r"vehicle px4:7: connect failed: no answer within"):
            await link.connect(0.5)
    finally:
        await link.close()
    with pytest.raises(LinkError, match="not connected"):
        await link.arm()


@async_test
async def test_offboard_setpoints_are_repeated_and_flown():
    async with mavlink_links(1, speedup=1.0) as (fleet, (link,)):
        ap = fleet.vehicles[0].autopilot
        await link.arm()
        await link.takeoff(3.0)
        assert await fleet.run_until(lambda: ap.alt_amsl_m - ap.home[2] > 2.8, 20.0)
        link.enu_origin = await link.home()
        await link.set_position_setpoint((2.0, 1.0, 3.0))
        await link.start_offboard()
        # one setpoint sent by the caller: the link repeats it, PX4 keeps OFFBOARD and flies there
        assert await fleet.run_until(lambda: math.dist(
            (ap.pos_ned_m[1], ap.pos_ned_m[0]), (2.0, 1.0)) < 0.2, 20.0)
        assert link.flight_mode == "OFFBOARD"
        await link.stop_offboard()
        await link.land()


def test_px4_modes_and_the_int32_parameter_encoding():
    assert px4_mode_name(4 << 16 | 4 << 24) == "AUTO.MISSION"
    assert px4_mode_name(6 << 16) == "OFFBOARD"
    assert px4_mode_name(4 << 16 | 3 << 24) == "AUTO.LOITER"
    for v in (0, 1, 301, -7, 2**31 - 1):
        assert decode_param(encode_int32(v), 6) == v
    assert decode_param(0.25, 9) == 0.25


@async_test
async def test_a_silent_vehicle_is_lost_then_found_and_connect_stays_idempotent():
    from gcs_plugin.links import mavlink_link
    from sim_harness.faults import VehicleFaults

    async with mavlink_links(1) as (fleet, (link,)):
        assert link.is_connected
        fleet.vehicles[0].set_faults(VehicleFaults(silent_at_s=0.0))
        lost = await link.connected_hub.wait_for(lambda c: not c,
                                                 mavlink_link.LINK_LOST_S + 3.0)
        assert lost is False and not link.is_connected
        await asyncio.wait_for(link.connect(1.0), 0.5)  # already on its vehicle: no new wait
        fleet.vehicles[0].set_faults(VehicleFaults())
        assert await link.connected_hub.wait_for(lambda c: c, 5.0)
        await link.arm()  # and it still commands the same vehicle
        assert fleet.vehicles[0].autopilot.armed


@async_test
async def test_the_light_is_confirmed_at_once_with_its_status_stream_at_2_hz():
    from gcs_plugin.links.mavlink_link import LIGHT_STATUS_HZ

    async with mavlink_links(1, speedup=1.0, link_kw={"light_output": 9},
                             params={"PWM_MAIN_FUNC9": 301}) as (fleet, (link,)):
        rates = fleet.vehicles[0].endpoint.stream_rates_hz
        assert rates[375] == pytest.approx(LIGHT_STATUS_HZ)  # ACTUATOR_OUTPUT_STATUS
        await link.arm()
        loop = asyncio.get_running_loop()
        t0 = loop.time()
        await link.set_light(True)
        st = await link.status_hub.wait_for(lambda s: s.light_on, 2.0)
        # the vehicle reports an output change at once, not at the next 0.5 s sample
        assert st.light_on and loop.time() - t0 < 0.3
        assert fleet.vehicles[0].autopilot.outputs_us[8] > 1500
