"""Real MAVSDK actions against two simulated vehicles at once: takeoff, goto (DO_REPOSITION),
hold, land, flight modes as MAVSDK decodes PX4's custom modes, geofence and rally points
through mission_raw, a 50 Hz position rate request
(MAV_CMD_SET_MESSAGE_INTERVAL) met in vehicle time, GPS-like unix time."""

from __future__ import annotations

import asyncio
import time

import pytest
from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.mission_raw import MissionItem as RawItem
from mavsdk.asyncio.plugins.mission_raw import MissionRawAsync
from mavsdk.asyncio.plugins.telemetry import FlightMode, TelemetryAsync

from sim_harness.fleet import Fleet
from sim_harness.geodesy import ned2geodetic
from sim_harness.ports import free_udp_ports
from tests.sim_harness.endpoint_helpers import first_matching

pytestmark = pytest.mark.timeout(120)


async def _connect(port: int):
    mavsdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    await mavsdk.add_any_connection(f"udpin://127.0.0.1:{port}")
    system = await mavsdk.first_autopilot(timeout_s=15.0)
    assert system is not None
    return mavsdk, system


async def _fly(fleet: Fleet, index: int, system) -> None:
    ap = fleet.vehicles[index].autopilot
    tel, action = TelemetryAsync(system), ActionAsync(system)
    assert await first_matching(tel.subscribe_health_all_ok(), bool, 20.0)
    await action.set_takeoff_altitude(5.0)
    await action.arm()
    await action.takeoff()
    assert await first_matching(tel.subscribe_flight_mode(), lambda m: m == FlightMode.TAKEOFF, 10)
    assert await first_matching(tel.subscribe_position(), lambda p: p.relative_altitude_m > 4.5, 30)
    # goto 8 m east of home, 7 m above home (AMSL altitude)
    lat, lon, alt = ned2geodetic(0.0, 8.0, -7.0, *ap.home)
    await action.goto_location(lat, lon, alt, float("nan"))
    pos = await first_matching(tel.subscribe_position(),
                       lambda p: abs(p.longitude_deg - lon) < 2e-6
                       and abs(p.absolute_altitude_m - alt) < 0.3, 40)
    assert pos is not None
    await action.hold()
    assert await first_matching(tel.subscribe_flight_mode(), lambda m: m == FlightMode.HOLD, 10)
    await action.land()
    assert await first_matching(tel.subscribe_flight_mode(), lambda m: m == FlightMode.LAND, 10)
    assert await first_matching(tel.subscribe_armed(), lambda a: not a, 60) is not None
    assert ap.alt_rel_home_m < 0.2


async def _fence_and_rally(fleet: Fleet, system) -> None:
    """mission_raw geofence (a 200 m square around home) and one rally point, up and down."""
    lat0, lon0, _ = fleet.vehicles[1].autopilot.home
    corners = [(-1e-3, -1.5e-3), (1e-3, -1.5e-3), (1e-3, 1.5e-3), (-1e-3, 1.5e-3)]
    fence = [RawItem(i, 5, 5001, 0, 1, 4.0, 0.0, 0.0, 0.0, round((lat0 + a) * 1e7),
                     round((lon0 + b) * 1e7), 0.0, 1) for i, (a, b) in enumerate(corners)]
    raw = MissionRawAsync(system)
    await raw.upload_geofence(fence)
    got = await raw.download_geofence()
    assert [(g.x, g.y, g.command) for g in got] == [(f.x, f.y, 5001) for f in fence]
    rally = [RawItem(0, 6, 5100, 0, 1, 0.0, 0.0, 0.0, 0.0, round(lat0 * 1e7),
                     round((lon0 + 1e-4) * 1e7), 10.0, 2)]
    await raw.upload_rally_points(rally)
    assert [r.y for r in await raw.download_rallypoints()] == [rally[0].y]
    assert len(fleet.vehicles[1].autopilot.get_items(1)) == 4


def test_two_vehicles_take_off_goto_hold_land() -> None:
    async def body() -> None:
        ports = free_udp_ports(2)
        async with Fleet(2, ports=ports, speedup=6.0, spacing_m=10.0) as fleet:
            (m1, s1), (m2, s2) = await asyncio.gather(_connect(ports[0]), _connect(ports[1]))
            try:
                assert {await s1.get_system_id(), await s2.get_system_id()} == {1, 2}
                tel = TelemetryAsync(s1)
                # 50 Hz position in vehicle time: count GLOBAL_POSITION_INT over 2 vehicle s.
                await tel.set_rate_position(50.0)
                assert fleet.vehicles[0].endpoint.stream_rates_hz[33] == pytest.approx(50.0)
                count, t0 = 0, None
                agen = tel.subscribe_position()
                try:
                    async for _ in agen:
                        if t0 is None:
                            t0 = fleet.t_s
                        count += 1
                        if fleet.t_s - t0 >= 2.0:
                            break
                finally:
                    await agen.aclose()
                assert count / (fleet.t_s - t0) == pytest.approx(50.0, rel=0.15)
                origin = await tel.get_gps_global_origin()  # REQUEST_MESSAGE(GPS_GLOBAL_ORIGIN)
                assert origin.latitude_deg == pytest.approx(fleet.homes[0][0], abs=1e-7)
                assert origin.altitude_m == pytest.approx(fleet.homes[0][2], abs=0.01)
                await tel.set_rate_attitude_quaternion(20.0)
                q = await first_matching(tel.subscribe_attitude_quaternion(), timeout_s=10)
                assert q.w ** 2 + q.x ** 2 + q.y ** 2 + q.z ** 2 == pytest.approx(1.0, abs=1e-5)
                epoch_us = await first_matching(tel.subscribe_unix_epoch_time(), timeout_s=10)
                assert abs(epoch_us / 1e6 - time.time()) < 3600  # GPS-like, not boot time
                await _fence_and_rally(fleet, s2)
                await asyncio.gather(_fly(fleet, 0, s1), _fly(fleet, 1, s2))
            finally:
                m1.destroy()
                m2.destroy()

    asyncio.run(body())
