"""The `battery_unknown` fault: a vehicle that does not estimate its charge, as an airframe
without a calibrated battery monitor. Parsed from the SPEC, applied at its vehicle time, seen on
the link as MAVLink's "unknown" (battery_remaining -1, current -1) with the voltage still there;
the vehicle still passes its pre-flight checks and arms."""

from __future__ import annotations

import asyncio

import pytest

from sim_harness.autopilot import PX4Mode
from sim_harness.errors import SimConfigError
from sim_harness.faults import VehicleFaults, format_fault_spec, parse_fault_spec
from sim_harness.fleet import Fleet
from sim_harness.ports import free_udp_ports
from tests.sim_harness.autopilot_helpers import Run, make_ap
from tests.sim_harness.endpoint_helpers import M, MavutilGcs

pytestmark = pytest.mark.timeout(60)


def test_spec_parses_formats_and_rejects_bad_values() -> None:
    spec = parse_fault_spec("1:battery_unknown;2:battery_unknown=30,loss=5")
    assert spec[1] == VehicleFaults(battery_unknown_at_s=0.0)
    assert spec[2].battery_unknown_at_s == 30.0 and spec[2].loss_pct == 5.0
    assert format_fault_spec(spec) == "1:battery_unknown;2:loss=5,battery_unknown=30"
    assert parse_fault_spec(format_fault_spec(spec)) == spec
    with pytest.raises(SimConfigError, match=r"entry 1.*battery_unknown must be a non-negative"):
        parse_fault_spec("1:battery_unknown=soon")
    with pytest.raises(SimConfigError, match=r"known: .*battery_unknown"):
        parse_fault_spec("1:battery_unkown=3")


def test_unknown_charge_arms_and_takes_no_charge_based_failsafe() -> None:
    ground = make_ap()
    ground.inject_battery(0.05)              # below BAT_CRIT_THR: refused while known ...
    assert ground.arm(True) == 1
    ground.inject_battery_unknown(True)      # ... the vehicle no longer knows it
    assert not ground.battery_remaining_known
    assert ground.arm(True) == 0
    ap = make_ap({"COM_LOW_BAT_ACT": 2})
    assert ap.arm(True) == 0 and ap.takeoff(5.0) == 0
    run = Run(ap)
    assert run.until(lambda a: a.mode == PX4Mode.AUTO_LOITER, 30.0)
    ap.inject_battery_unknown(True)
    ap.inject_battery(0.06)
    run.for_(2.0)
    assert not run.kinds("failsafe") and ap.in_air
    ap.inject_battery_unknown(False)         # the estimate is back: PX4 acts on it
    run.step()
    assert run.kinds("failsafe") and ap.mode == PX4Mode.AUTO_LAND


def test_fault_sets_the_mavlink_battery_fields_and_health_still_passes() -> None:
    ports = free_udp_ports(2)
    gcs = [MavutilGcs(p) for p in ports]

    def unknown(m) -> bool:
        return m.battery_remaining == -1

    async def body() -> None:
        async with Fleet(2, ports=ports, speedup=5.0,
                         faults="1:battery_unknown;2:battery_unknown=3") as fleet:
            for c in gcs:
                await asyncio.to_thread(c.wait_heartbeat)
            # Vehicle 1: unknown from t=0, in both messages; voltage still reported.
            st = await asyncio.to_thread(gcs[0].recv, "SYS_STATUS", 5.0)
            assert st.battery_remaining == -1 and st.current_battery == -1
            assert 14.0 < st.voltage_battery / 1000 < 17.0
            health = st.onboard_control_sensors_health
            assert st.onboard_control_sensors_present & M.MAV_SYS_STATUS_SENSOR_BATTERY
            assert health & M.MAV_SYS_STATUS_SENSOR_BATTERY
            assert health & M.MAV_SYS_STATUS_PREARM_CHECK
            bs = await asyncio.to_thread(gcs[0].recv, "BATTERY_STATUS", 5.0)
            assert bs.battery_remaining == -1 and bs.current_battery == -1
            assert bs.current_consumed == -1 and bs.energy_consumed == -1
            assert bs.voltages[0] == st.voltage_battery and bs.voltages[1] == 65535
            # Vehicle 2: a charge until t=3 (its first SYS_STATUS, buffered since t=0), unknown
            # from then on.
            first = await asyncio.to_thread(gcs[1].recv, "SYS_STATUS", 5.0)
            assert first.battery_remaining == 100 and first.current_battery == -1
            later = await asyncio.to_thread(gcs[1].recv, "BATTERY_STATUS", 10.0, unknown)
            assert later is not None and fleet.t_s >= 3.0
            assert await asyncio.to_thread(gcs[1].recv, "SYS_STATUS", 5.0, unknown)
            # A vehicle with an unknown charge arms, as PX4 without a calibrated monitor.
            res = await asyncio.to_thread(gcs[0].command, M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
            assert res == M.MAV_RESULT_ACCEPTED and fleet.vehicles[0].autopilot.armed
            # Taking the fault away brings the charge back on the link.
            fleet.vehicles[0].set_faults(VehicleFaults())
            back = await asyncio.to_thread(gcs[0].recv, "SYS_STATUS", 5.0,
                                           lambda m: m.battery_remaining >= 0)
            assert back is not None and back.battery_remaining > 95

    try:
        asyncio.run(body())
    finally:
        for c in gcs:
            c.close()
