"""Lights and the commands PX4 refuses, as measured on PX4 SITL (../shared/px4_sitl/README.md,
"Known quirks"), from a real client: pymavlink for the mission protocol and COMMAND_LONG, MAVSDK
for DO_SET_ACTUATOR and ACTUATOR_OUTPUT_STATUS."""

from __future__ import annotations

import asyncio
import math

import pytest
from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync

from sim_harness.fleet import Fleet
from sim_harness.geodesy import ned2geodetic
from sim_harness.ports import free_udp_ports
from tests.sim_harness.endpoint_helpers import Item, M, MavutilGcs, first_matching

pytestmark = pytest.mark.timeout(120)
HOME = (47.397742, 8.545594, 488.0)
NAN = math.nan


def _wp(north_m: float, up_m: float) -> Item:
    return Item(M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, M.MAV_CMD_NAV_WAYPOINT,
                round(ned2geodetic(north_m, 0.0, 0.0, *HOME)[0] * 1e7), round(HOME[1] * 1e7), up_m,
                param2=0.5)


def _do(command: int, *params: float) -> Item:
    p = [*params, 0.0, 0.0, 0.0, 0.0][:4]
    return Item(M.MAV_FRAME_MISSION, command, 0, 0, 0.0, *p)


def _run(body, params=None, **fleet_kw) -> None:
    (port,) = free_udp_ports(1)
    g = MavutilGcs(port)

    async def main() -> None:
        async with Fleet(1, ports=[port], speedup=2.0, params=params, **fleet_kw) as fleet:
            await asyncio.to_thread(g.wait_heartbeat)
            await body(fleet, g)

    try:
        asyncio.run(main())
    finally:
        g.close()


@pytest.mark.parametrize("command", [M.MAV_CMD_DO_SET_SERVO, M.MAV_CMD_DO_SET_RELAY,
                                     M.MAV_CMD_DO_REPEAT_SERVO])
def test_mission_upload_refuses_servo_items_like_px4(command: int) -> None:
    items = [_wp(0, 5), _do(command, 9, 1900), _wp(5, 5), _wp(10, 5)]

    async def body(fleet: Fleet, g: MavutilGcs) -> None:
        ap = fleet.vehicles[0].autopilot
        requested: list[int] = []
        mav = g.conn.mav
        mav.mission_count_send(1, 1, len(items), 0)
        while True:
            msg = await asyncio.to_thread(
                g.recv, ["MISSION_REQUEST_INT", "MISSION_ACK", "STATUSTEXT"], 5.0)
            assert msg is not None, "the vehicle went silent during the upload"
            if msg.get_type() == "STATUSTEXT":
                text = (msg.severity, msg.text)
                continue
            if msg.get_type() == "MISSION_ACK":
                ack = msg.type
                break
            requested.append(msg.seq)
            it = items[msg.seq]
            mav.mission_item_int_send(1, 1, msg.seq, it.frame, it.command, 0, 1, it.param1,
                                      it.param2, it.param3, it.param4, it.x, it.y, it.z, 0)
        # The upload ends at the refused item (seq 1): never asked for 2 or 3.
        assert ack == M.MAV_MISSION_UNSUPPORTED
        assert max(requested) == 1
        late = await asyncio.to_thread(g.recv, "STATUSTEXT", 2.0,
                                       lambda m: "Invalid item" in m.text)
        got = text if "Invalid item" in text[1] else (late.severity, late.text)
        assert got == (M.MAV_SEVERITY_CRITICAL, "IGN MISSION_ITEM: Invalid item")
        assert ap.get_items(0) == []  # nothing stored

    _run(body)


def test_condition_delay_uploads_but_the_mission_cannot_start() -> None:
    items = [_wp(0, 5), _do(M.MAV_CMD_CONDITION_DELAY, 2), _wp(5, 5)]

    async def body(fleet: Fleet, g: MavutilGcs) -> None:
        result, _ = await asyncio.to_thread(g.upload, items)
        assert result == M.MAV_MISSION_ACCEPTED
        st = await asyncio.to_thread(g.recv, "STATUSTEXT", 5.0,
                                     lambda m: "Mission rejected" in m.text)
        assert st.text == "Mission rejected: item 2: unsupported cmd: 112"
        assert st.severity == M.MAV_SEVERITY_CRITICAL
        assert await asyncio.to_thread(g.command, M.MAV_CMD_MISSION_START, 0, 0) == \
            M.MAV_RESULT_DENIED
        mode = await asyncio.to_thread(g.command, M.MAV_CMD_DO_SET_MODE,
                                       M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 4, 4)
        assert mode == M.MAV_RESULT_TEMPORARILY_REJECTED
        assert fleet.vehicles[0].autopilot.mode.name != "AUTO_MISSION"

    _run(body)


def test_command_results_as_px4_answers_them() -> None:
    async def body(fleet: Fleet, g: MavutilGcs) -> None:
        results = {}
        for cmd, params in [(183, (9, 1900)), (181, (0, 1)), (184, (9, 1900, 2, 1)),
                            (224, (1,)), (187, (1.0, NAN, NAN, NAN, NAN, NAN, 0)),
                            (178, (1, 2.0, -1))]:
            results[cmd] = await asyncio.to_thread(g.command, cmd, *params)
        assert results == {183: M.MAV_RESULT_UNSUPPORTED, 181: M.MAV_RESULT_UNSUPPORTED,
                           184: M.MAV_RESULT_UNSUPPORTED, 224: M.MAV_RESULT_UNSUPPORTED,
                           187: M.MAV_RESULT_ACCEPTED, 178: M.MAV_RESULT_ACCEPTED}

    _run(body)


def test_accept_servo_option_takes_do_set_servo() -> None:
    async def body(fleet: Fleet, g: MavutilGcs) -> None:
        result, _ = await asyncio.to_thread(g.upload, [_wp(0, 5), _do(183, 9, 1900)])
        assert result == M.MAV_MISSION_ACCEPTED
        assert await asyncio.to_thread(g.command, 183, 9, 1900) == M.MAV_RESULT_ACCEPTED
        so = await asyncio.to_thread(g.recv, "SERVO_OUTPUT_RAW", 5.0,
                                     lambda m: m.servo9_raw == 1900)
        assert so is not None

    _run(body, accept_servo=True)


async def _mavsdk(port: int):
    mavsdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    await mavsdk.add_any_connection(f"udpin://127.0.0.1:{port}")
    system = await mavsdk.first_autopilot(timeout_s=15.0)
    assert system is not None
    return mavsdk, system


@pytest.mark.parametrize("func9", [301, 0])
def test_set_actuator_drives_output_only_with_its_function(func9: int) -> None:
    """MAVSDK action.set_actuator (DO_SET_ACTUATOR COMMAND_LONG): output 9 follows actuator
    set 1 — 900 us disarmed, 2000 at +1, 1000 at -1, 1500 at 0 — only when PWM_MAIN_FUNC9 is
    301; without the function the command is accepted and output 9 stays 0 (disabled)."""
    (port,) = free_udp_ports(1)

    async def main() -> None:
        async with Fleet(1, ports=[port], speedup=2.0,
                         params={"PWM_MAIN_FUNC9": func9}) as fleet:
            ap = fleet.vehicles[0].autopilot
            _m, system = await _mavsdk(port)
            tel, act = TelemetryAsync(system), ActionAsync(system)
            await tel.set_rate_actuator_output_status(10.0)  # PX4 streams it only on request

            async def output9(pred) -> float:
                a = await first_matching(tel.subscribe_actuator_output_status(),
                                         lambda a: len(a.actuator) >= 9 and pred(a.actuator[8]),
                                         10.0)
                return a.actuator[8]

            idle = 900.0 if func9 else 0.0
            assert await output9(lambda v: v == idle) == idle
            await act.set_actuator(1, 1.0)          # disarmed: still the disarmed value
            assert ap.actuator_sets[0] == 1.0 and ap.outputs_us[8] == idle
            assert await first_matching(tel.subscribe_health_all_ok(), bool, 20.0)
            await act.arm()
            for value, expected in ((1.0, 2000.0), (-1.0, 1000.0), (0.0, 1500.0)):
                await act.set_actuator(1, value)
                want = expected if func9 else 0.0
                assert await output9(lambda v, w=want: v == w) == want
                assert ap.outputs_us[8] == want and ap.actuator_sets[0] == value
                assert ap.light_on is (func9 != 0 and expected > 1500)
            await act.disarm()

    asyncio.run(main())
