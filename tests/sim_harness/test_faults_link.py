"""Faults seen through MAVLink: link outage → data-link-loss failsafe, GPS loss, battery drop,
a vehicle that goes silent."""

from __future__ import annotations

import asyncio

import pytest

from sim_harness.faults import VehicleFaults
from sim_harness.fleet import Fleet
from sim_harness.ports import free_udp_ports
from tests.sim_harness.endpoint_helpers import M, MavutilGcs

pytestmark = pytest.mark.timeout(90)


def test_link_outage_triggers_the_data_link_loss_failsafe() -> None:
    (port,) = free_udp_ports(1)
    g = MavutilGcs(port)

    async def body() -> None:
        params = {"COM_DL_LOSS_T": 5, "NAV_DLL_ACT": 2, "MIS_TAKEOFF_ALT": 5.0}
        async with Fleet(1, ports=[port], speedup=5.0, faults="1:outage=20-80",
                         params=params) as fleet:
            ap = fleet.vehicles[0].autopilot
            await asyncio.to_thread(g.wait_heartbeat)
            g.start_heartbeats(0.1)  # 2 Hz of vehicle time at speedup 5
            assert await asyncio.to_thread(g.command, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
            assert await asyncio.to_thread(g.command, M.MAV_CMD_NAV_TAKEOFF) == 0
            assert await fleet.run_until(lambda: ap.in_air and ap.alt_rel_home_m > 3, 20)
            # Before the outage the GCS heartbeats keep it where it is.
            assert await fleet.run_until(lambda: fleet.t_s > 19.0, 20)
            assert ap.mode.name != "AUTO_RTL"
            # The outage starts at t=20; COM_DL_LOSS_T=5 s later NAV_DLL_ACT=2 returns home.
            assert await fleet.run_until(lambda: ap.mode.name == "AUTO_RTL", 20)
            assert 25.0 - 0.5 <= fleet.t_s <= 25.0 + 2.0
            assert fleet.vehicles[0].transport.dropped_datagrams > 0

    try:
        asyncio.run(body())
    finally:
        g.close()


def test_gps_loss_battery_drop_and_silence_show_on_the_link() -> None:
    ports = free_udp_ports(3)
    gcs = [MavutilGcs(p) for p in ports]

    async def body() -> None:
        spec = "1:gps_loss=3;2:battery=0.1@2;3:silent=4"
        async with Fleet(3, ports=ports, speedup=4.0, faults=spec) as fleet:
            for c in gcs:
                await asyncio.to_thread(c.wait_heartbeat)
            assert await fleet.run_until(lambda: fleet.t_s > 5.0, 20)
            gps = await asyncio.to_thread(gcs[0].recv, "GPS_RAW_INT", 5.0,
                                          lambda m: m.fix_type < 3)
            assert gps is not None
            st = await asyncio.to_thread(gcs[0].recv, "SYS_STATUS", 5.0)
            assert not st.onboard_control_sensors_health & M.MAV_SYS_STATUS_SENSOR_GPS
            assert not st.onboard_control_sensors_health & M.MAV_SYS_STATUS_PREARM_CHECK
            res = await asyncio.to_thread(gcs[0].command, M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
            assert res == M.MAV_RESULT_TEMPORARILY_REJECTED
            text = await asyncio.to_thread(gcs[0].recv, "STATUSTEXT", 5.0,
                                           lambda m: "Arming denied" in m.text)
            assert text is not None and text.severity <= M.MAV_SEVERITY_CRITICAL
            bat = await asyncio.to_thread(gcs[1].recv, "BATTERY_STATUS", 5.0,
                                          lambda m: m.battery_remaining <= 10)
            assert bat is not None
            # Vehicle 3 went silent at t=4: drain what was in flight, then nothing comes.
            await asyncio.to_thread(gcs[2].recv, "NO_SUCH_MESSAGE", 0.5)
            assert await asyncio.to_thread(gcs[2].recv, None, 1.5) is None
            assert fleet.vehicles[2].transport.dropped_datagrams > 0
            # ... and it does not hear commands either.
            with pytest.raises(TimeoutError):
                await asyncio.to_thread(gcs[2].command, M.MAV_CMD_COMPONENT_ARM_DISARM, 1,
                                        timeout_s=1.0, retries=1)

    try:
        asyncio.run(body())
    finally:
        for c in gcs:
            c.close()


def test_faults_can_change_while_running() -> None:
    (port,) = free_udp_ports(1)
    g = MavutilGcs(port)

    async def body() -> None:
        async with Fleet(1, ports=[port], speedup=4.0) as fleet:
            v = fleet.vehicles[0]
            await asyncio.to_thread(g.wait_heartbeat)
            v.set_faults(VehicleFaults(silent_at_s=0.0, reject_mission=True))
            await asyncio.to_thread(g.recv, "NO_SUCH_MESSAGE", 0.3)  # drain datagrams in flight
            assert await asyncio.to_thread(g.recv, None, 1.0) is None
            v.set_faults(VehicleFaults(reject_mission=True))
            assert await asyncio.to_thread(g.wait_heartbeat, 5.0) is not None
            result, _ = await asyncio.to_thread(g.upload, [])
            assert result == M.MAV_MISSION_DENIED
            v.set_faults(VehicleFaults())
            result, _ = await asyncio.to_thread(g.upload, [])
            assert result == M.MAV_MISSION_ACCEPTED

    try:
        asyncio.run(body())
    finally:
        g.close()
