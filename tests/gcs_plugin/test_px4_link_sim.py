"""PX4Link against sim_harness vehicles: real MAVSDK over UDP loopback on free ports."""

from __future__ import annotations

import asyncio

import pytest

from gcs_plugin.errors import LinkError, LinkTimeout, MissionRejected
from gcs_plugin.links.base import VehicleLink
from gcs_plugin.links.px4 import PX4Link
from gcs_plugin.links.px4_telemetry import battery_remaining_frac
from gcs_plugin.swarm.fleet import SwarmController
from sim_harness.geodesy import ned2geodetic
from sim_harness.ports import free_udp_ports
from tests.gcs_plugin.sim_helpers import async_test, sim_links, waypoint_items

pytestmark = pytest.mark.timeout(90)


def _square(n_side: int = 5, size_m: float = 4.0, up_m: float = 5.0):
    pts = []
    for side in range(4):
        for k in range(n_side):
            f = size_m * k / n_side
            pts.append([(f, 0), (size_m, f), (size_m - f, size_m), (0, size_m - f)][side])
    return [(e, n, up_m) for e, n in pts]


@async_test
async def test_connect_ready_upload_verify_download_and_telemetry():
    async with sim_links(1) as (fleet, (link,)):
        assert isinstance(link, VehicleLink)
        assert link.name == "px4:1" and link.system_id == 1
        home = await link.home()
        assert home.lat_deg == pytest.approx(47.397742, abs=1e-6)
        items = waypoint_items(home, _square(), speed_m_s=2.0)
        await link.upload_mission(items)
        got = await link.download_mission()
        assert [(i.seq, i.command, i.x, i.y) for i in got] == \
            [(i.seq, i.command, i.x, i.y) for i in items]
        from mission.items import fence_items

        corners = [ned2geodetic(n, e, 0.0, home.lat_deg, home.lon_deg, home.alt_amsl_m)[:2]
                   for n, e in ((-50, -50), (-50, 50), (50, 50), (50, -50))]  # 100 m square
        fence = fence_items(tuple(corners))
        await link.upload_geofence(fence)
        stored = fleet.vehicles[0].autopilot.get_items(1)
        assert [(f.command, f.x, f.y) for f in stored] == [(f.command, f.x, f.y) for f in fence]
        pos = await asyncio.wait_for(anext(link.positions()), 5.0)
        assert pos.pos_enu_m is not None and abs(pos.pos_enu_m[2]) < 0.5
        st = await asyncio.wait_for(anext(link.statuses()), 5.0)
        assert not st.armed and not st.in_air


@async_test
async def test_connect_timeout_names_vehicle_and_step():
    (port,) = free_udp_ports(1)
    link = PX4Link(f"udpin://127.0.0.1:{port}", system_id=7)
    try:
        with pytest.raises(LinkTimeout, match=r"vehicle px4:7: connect failed: no answer within"):
            await link.connect(1.0)
    finally:
        await link.close()
    with pytest.raises(LinkError, match="not connected"):
        await link.arm()


@async_test
async def test_upload_under_20_percent_loss_succeeds_and_verifies():
    async with sim_links(1, faults="1:loss=20", seed=3) as (fleet, (link,)):
        items = waypoint_items(await link.home(), _square(n_side=3))
        await link.upload_mission(items, timeout_s=60.0)
        stored = fleet.vehicles[0].autopilot.get_items(0)
        assert len(stored) == len(items)
        assert [s.x for s in stored] == [i.x for i in items]


@async_test
async def test_rejected_mission_is_reported_for_that_vehicle_only():
    async with sim_links(3, faults="2:reject_mission") as (_fleet, links):
        swarm = SwarmController(links)
        missions = {link.name: waypoint_items(await link.home(), _square()) for link in links}
        res = await swarm.upload_all(missions)
        assert res["px4:1"].ok and res["px4:3"].ok
        assert not res["px4:2"].ok
        assert res["px4:2"].error_type == MissionRejected.__name__
        assert "px4:2" in res["px4:2"].error and "upload_mission" in res["px4:2"].error


@async_test
async def test_params_get_set_and_restore():
    from gcs_plugin.swarm.execution import tuned_params

    async with sim_links(1) as (fleet, (link,)):
        before = await link.get_param("MPC_Z_V_AUTO_UP")
        ap = fleet.vehicles[0].autopilot
        async with tuned_params(link, {"MPC_Z_V_AUTO_UP": 1.25, "NAV_MC_ALT_RAD": 0.2}) as prev:
            assert prev["MPC_Z_V_AUTO_UP"] == pytest.approx(before)
            assert ap.params.get("MPC_Z_V_AUTO_UP") == pytest.approx(1.25)
            assert ap.params.get("NAV_MC_ALT_RAD") == pytest.approx(0.2)
        assert ap.params.get("MPC_Z_V_AUTO_UP") == pytest.approx(before)
        assert ap.params.get("NAV_MC_ALT_RAD") == pytest.approx(prev["NAV_MC_ALT_RAD"])
        with pytest.raises(LinkError, match="get_param NO_SUCH_PARAM"):
            await link.get_param("NO_SUCH_PARAM", timeout_s=5.0)


@async_test
async def test_port_already_taken_is_a_link_error_naming_the_url():
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as taken:
        taken.bind(("127.0.0.1", 0))
        port = taken.getsockname()[1]
        link = PX4Link(f"udpin://127.0.0.1:{port}", system_id=3)
        try:
            with pytest.raises(LinkError, match=rf"px4:3: connect failed: .*{port}"):
                await link.connect(1.0)
        finally:
            await link.close()


@async_test
async def test_unknown_charge_reports_voltage_without_a_charge():
    # The vehicle sends battery_remaining -1 (unknown) in SYS_STATUS and BATTERY_STATUS; MAVSDK
    # 4 hands that on as remaining_percent -1.0 (not NaN), which must not become -1 %.
    async with sim_links(2, faults="2:battery_unknown") as (_fleet, (known, unknown)):
        b = await asyncio.wait_for(anext(unknown.batteries()), 5.0)
        assert b.remaining_frac is None and 14.0 < b.voltage_v < 17.0
        b1 = await asyncio.wait_for(anext(known.batteries()), 5.0)
        assert b1.remaining_frac == pytest.approx(1.0, abs=0.01)
        assert b1.voltage_v == pytest.approx(b.voltage_v, abs=0.05)


def test_battery_remaining_frac_maps_mavsdk_unknowns_to_none():
    assert battery_remaining_frac(57.0) == pytest.approx(0.57)
    assert battery_remaining_frac(0.0) == 0.0 and battery_remaining_frac(100.0) == 1.0
    for unknown in (-1.0, float("nan"), float("inf"), 101.0):
        assert battery_remaining_frac(unknown) is None
