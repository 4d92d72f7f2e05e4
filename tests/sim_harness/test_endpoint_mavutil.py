"""The simulated vehicle's MAVLink as pymavlink's own client (mavutil) sees it, over UDP loopback.

Heartbeat encoding, parameters (bytewise INT32), commands, the mission protocol for missions,
fences and rally points, its refusals (NO_SPACE above 10000 items, unsupported commands,
injected rejection) and its retries under 20 % packet loss.
"""

from __future__ import annotations

import asyncio
import struct

import pytest

from sim_harness.fleet import Fleet
from sim_harness.ports import free_udp_ports
from tests.sim_harness.endpoint_helpers import Item, M, MavutilGcs

pytestmark = pytest.mark.timeout(60)

LAT0, LON0 = 47.397742, 8.545594


def _waypoints(n: int, rel_alt_m: float = 10.0) -> list[Item]:
    return [
        Item(M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, M.MAV_CMD_NAV_WAYPOINT,
             int((LAT0 + 1e-5 * i) * 1e7), int(LON0 * 1e7), rel_alt_m, param2=0.5)
        for i in range(n)
    ]


async def _with_gcs(fleet_kwargs: dict, body, n: int = 1):
    ports = free_udp_ports(n)
    gcs = [MavutilGcs(p) for p in ports]
    try:
        async with Fleet(n, ports=ports, **fleet_kwargs) as fleet:
            for g in gcs:
                await asyncio.to_thread(g.wait_heartbeat)
            return await body(fleet, gcs)
    finally:
        for g in gcs:
            g.close()


def test_heartbeat_params_and_commands() -> None:
    async def body(fleet: Fleet, gcs: list[MavutilGcs]):
        g = gcs[0]
        hb = await asyncio.to_thread(g.recv, "HEARTBEAT", 5.0)
        assert hb.autopilot == M.MAV_AUTOPILOT_PX4 and hb.type == M.MAV_TYPE_QUADROTOR
        assert hb.base_mode & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        assert not hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
        main, sub = fleet.vehicles[0].autopilot.mode.value
        assert hb.custom_mode == (main << 16) | (sub << 24)

        # INT32 parameters travel bytewise, REAL32 as floats.
        pv = await asyncio.to_thread(g.param_read, "COM_DL_LOSS_T")
        assert pv.param_type == M.MAV_PARAM_TYPE_INT32
        assert struct.unpack("<i", struct.pack("<f", pv.param_value))[0] == int(
            fleet.vehicles[0].autopilot.params.get("COM_DL_LOSS_T"))
        raw7 = struct.unpack("<f", struct.pack("<i", 3))[0]
        echo = await asyncio.to_thread(g.param_set, "NAV_DLL_ACT", raw7, M.MAV_PARAM_TYPE_INT32)
        assert struct.unpack("<i", struct.pack("<f", echo.param_value))[0] == 3
        assert fleet.vehicles[0].autopilot.params.get("NAV_DLL_ACT") == 3
        echo = await asyncio.to_thread(g.param_set, "MIS_TAKEOFF_ALT", 7.5, M.MAV_PARAM_TYPE_REAL32)
        assert echo.param_value == pytest.approx(7.5)
        assert echo.param_count == len(fleet.vehicles[0].autopilot.params.names())

        # Commands: unknown -> UNSUPPORTED; arm accepted; mode encoding round trip.
        res = await asyncio.to_thread(g.command, 31337)
        assert res == M.MAV_RESULT_UNSUPPORTED
        res = await asyncio.to_thread(g.command, M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        assert res == M.MAV_RESULT_ACCEPTED
        hb = await asyncio.to_thread(
            g.recv, "HEARTBEAT", 5.0, lambda m: m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)
        assert hb is not None
        res = await asyncio.to_thread(g.command, M.MAV_CMD_COMPONENT_ARM_DISARM, 0)
        assert res == M.MAV_RESULT_ACCEPTED
        res = await asyncio.to_thread(g.command, M.MAV_CMD_DO_CHANGE_SPEED, 1, 3.5, -1)
        assert res == M.MAV_RESULT_ACCEPTED
        res = await asyncio.to_thread(g.command, M.MAV_CMD_DO_CHANGE_SPEED, 1, -1, -1)
        assert res == M.MAV_RESULT_ACCEPTED  # -1: no change
        res = await asyncio.to_thread(g.command, M.MAV_CMD_DO_CHANGE_SPEED, 1, -7, -1)
        assert res == M.MAV_RESULT_DENIED
        res = await asyncio.to_thread(g.command, M.MAV_CMD_DO_SET_MODE, 0, 4, 3)
        assert res == M.MAV_RESULT_DENIED  # base mode without the custom-mode flag

        # Message interval and request.
        res = await asyncio.to_thread(
            g.command, M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ALTITUDE, 20_000)
        assert res == M.MAV_RESULT_ACCEPTED
        assert fleet.vehicles[0].endpoint.stream_rates_hz[M.MAVLINK_MSG_ID_ALTITUDE] == 50.0
        res = await asyncio.to_thread(
            g.command, M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
        assert res == M.MAV_RESULT_ACCEPTED
        av = await asyncio.to_thread(g.recv, "AUTOPILOT_VERSION", 3.0)
        assert av.capabilities & M.MAV_PROTOCOL_CAPABILITY_MISSION_INT
        assert av.capabilities & M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
        st = await asyncio.to_thread(g.recv, "SYSTEM_TIME", 3.0)
        assert st.time_unix_usec > 1.7e15  # a unix time, like GPS gives

    asyncio.run(_with_gcs({"speedup": 2.0}, body))


def test_mission_fence_rally_upload_download_and_clear() -> None:
    async def body(fleet: Fleet, gcs: list[MavutilGcs]):
        g = gcs[0]
        items = _waypoints(30)
        result, _ = await asyncio.to_thread(g.upload, items)
        assert result == M.MAV_MISSION_ACCEPTED
        got = await asyncio.to_thread(g.download)
        assert [(m.x, m.y, m.z, m.command, m.frame) for m in got] == [
            (i.x, i.y, i.z, i.command, i.frame) for i in items]
        assert len(fleet.vehicles[0].autopilot.get_items(0)) == 30

        fence = [
            Item(M.MAV_FRAME_GLOBAL_INT, M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
                 int((LAT0 + dy) * 1e7), int((LON0 + dx) * 1e7), 0.0, param1=4)
            for dx, dy in ((-1e-3, -1e-3), (1e-3, -1e-3), (1e-3, 1e-3), (-1e-3, 1e-3))
        ]
        result, _ = await asyncio.to_thread(g.upload, fence, M.MAV_MISSION_TYPE_FENCE)
        assert result == M.MAV_MISSION_ACCEPTED
        rally = [Item(M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, M.MAV_CMD_NAV_RALLY_POINT,
                      int(LAT0 * 1e7), int((LON0 + 2e-4) * 1e7), 15.0)]
        result, _ = await asyncio.to_thread(g.upload, rally, M.MAV_MISSION_TYPE_RALLY)
        assert result == M.MAV_MISSION_ACCEPTED
        got_fence = await asyncio.to_thread(g.download, M.MAV_MISSION_TYPE_FENCE)
        assert [m.x for m in got_fence] == [f.x for f in fence]
        assert len(await asyncio.to_thread(g.download, M.MAV_MISSION_TYPE_RALLY)) == 1
        assert len(await asyncio.to_thread(g.download)) == 30  # the mission is untouched

        g.conn.mav.mission_clear_all_send(g.target, 1, M.MAV_MISSION_TYPE_ALL)
        ack = await asyncio.to_thread(g.recv, "MISSION_ACK", 3.0)
        assert ack.type == M.MAV_MISSION_ACCEPTED
        assert await asyncio.to_thread(g.download) == []
        assert await asyncio.to_thread(g.download, M.MAV_MISSION_TYPE_FENCE) == []

    asyncio.run(_with_gcs({"speedup": 2.0}, body))


def test_mission_refusals() -> None:
    async def body(fleet: Fleet, gcs: list[MavutilGcs]):
        g, g2 = gcs
        # More than PX4's 10000 items: refused at MISSION_COUNT with NO_SPACE.
        g.conn.mav.mission_count_send(1, 1, 10001, 0)
        ack = await asyncio.to_thread(g.recv, "MISSION_ACK", 3.0)
        assert ack.type == M.MAV_MISSION_NO_SPACE
        # A command PX4 missions do not know -> the Autopilot's MAV_MISSION_UNSUPPORTED.
        bad = [*_waypoints(2), Item(M.MAV_FRAME_MISSION, 31337, 0, 0, 0.0)]
        result, _ = await asyncio.to_thread(g.upload, bad)
        assert result == M.MAV_MISSION_UNSUPPORTED
        assert fleet.vehicles[0].autopilot.get_items(0) == []
        # Injected fault: vehicle 2 rejects every upload.
        result, _ = await asyncio.to_thread(g2.upload, _waypoints(3))
        assert result == M.MAV_MISSION_DENIED
        assert fleet.vehicles[1].autopilot.get_items(0) == []

    asyncio.run(_with_gcs({"speedup": 2.0, "faults": "2:reject_mission"}, body, n=2))


def test_upload_under_20_percent_loss_needs_retries_and_succeeds() -> None:
    async def body(fleet: Fleet, gcs: list[MavutilGcs]):
        g = gcs[0]
        items = _waypoints(40)
        result, client_resends = await asyncio.to_thread(g.upload, items, 0, 45.0, 0.4)
        assert result == M.MAV_MISSION_ACCEPTED
        server = fleet.vehicles[0].endpoint.missions
        # Loss was real: someone had to repeat (vehicle re-requests and/or client resends).
        assert server.rerequests + client_resends > 0
        assert fleet.vehicles[0].transport.dropped_datagrams > 0
        stored = fleet.vehicles[0].autopilot.get_items(0)
        assert [(s.x, s.y) for s in stored] == [(i.x, i.y) for i in items]

    asyncio.run(_with_gcs({"speedup": 1.0, "faults": "1:loss=20", "seed": 3}, body))


def test_mission_progress_messages_during_a_flight() -> None:
    """MISSION_ITEM_REACHED per item, MISSION_CURRENT on change with total and state,
    MISSION_SET_CURRENT; a mission started on the ground climbs, flies, holds at the end."""

    async def body(fleet: Fleet, gcs: list[MavutilGcs]):
        g = gcs[0]
        items = _waypoints(3, rel_alt_m=6.0)
        result, _ = await asyncio.to_thread(g.upload, items)
        assert result == M.MAV_MISSION_ACCEPTED
        cur = await asyncio.to_thread(g.recv, "MISSION_CURRENT", 5.0)
        assert cur.total == 3 and cur.mission_state == M.MISSION_STATE_NOT_STARTED
        # SET_CURRENT before the start: the mission begins at item 1.
        g.conn.mav.mission_set_current_send(g.target, 1, 1)
        cur = await asyncio.to_thread(g.recv, "MISSION_CURRENT", 5.0, lambda m: m.seq == 1)
        assert cur is not None
        assert await asyncio.to_thread(g.command, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
        assert await asyncio.to_thread(g.command, M.MAV_CMD_MISSION_START, 1) == 0

        def collect():
            reached, states = [], set()
            while True:
                m = g.recv(["MISSION_ITEM_REACHED", "MISSION_CURRENT"], 30.0)
                if m is None:
                    return reached, states
                if m.get_type() == "MISSION_ITEM_REACHED":
                    if not reached or reached[-1] != m.seq:
                        reached.append(m.seq)
                else:
                    states.add(m.mission_state)
                    if m.mission_state == M.MISSION_STATE_COMPLETE:
                        return reached, states

        reached, states = await asyncio.to_thread(collect)
        assert reached == [1, 2]
        assert M.MISSION_STATE_ACTIVE in states and M.MISSION_STATE_COMPLETE in states
        ap = fleet.vehicles[0].autopilot
        assert ap.mode.name == "AUTO_LOITER" and ap.in_air  # PX4 holds at mission end
        assert ap.alt_rel_home_m == pytest.approx(6.0, abs=0.3)

    asyncio.run(_with_gcs({"speedup": 8.0}, body))
