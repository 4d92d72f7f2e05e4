"""Offboard over MAVLink (pymavlink client): PX4's rules — setpoints must stream before the
switch, local NED and global-int setpoints with type_mask, a stream that stops → failsafe;
also DO_SET_ACTUATOR → light on output 9 (PWM_MAIN_FUNC9 = 301) in SERVO_OUTPUT_RAW and in the
flight log, DO_SET_SERVO refused as PX4 refuses it."""

from __future__ import annotations

import asyncio
import math
import threading
from pathlib import Path

import numpy as np
import pytest

from sim_harness.fleet import Fleet
from sim_harness.flight_log import read_flight_log
from sim_harness.geodesy import ned2geodetic
from sim_harness.ports import free_udp_ports
from tests.sim_harness.endpoint_helpers import M, MavutilGcs

pytestmark = pytest.mark.timeout(90)

POS_ONLY = 0b0000_1111_1111_1000  # ignore velocity, acceleration, yaw, yaw rate
OFFBOARD = (6, 0)


class SetpointStream:
    """Streams one setpoint from a thread at `hz` (wall time) until stopped."""

    def __init__(self, gcs: MavutilGcs, hz: float = 20.0) -> None:
        self.gcs, self.period_s = gcs, 1.0 / hz
        self.msg: tuple | None = None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        mav = self.gcs.conn.mav
        while not self._stop.wait(self.period_s):
            if self.msg is None:
                continue
            kind, args = self.msg
            if kind == "local":
                mav.set_position_target_local_ned_send(0, 1, 1, M.MAV_FRAME_LOCAL_NED, *args)
            else:
                mav.set_position_target_global_int_send(
                    0, 1, 1, M.MAV_FRAME_GLOBAL_INT, *args)

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2)


def test_offboard_rules_setpoints_and_loss_failsafe(tmp_path: Path) -> None:
    (port,) = free_udp_ports(1)
    g = MavutilGcs(port)
    stream = None

    async def body() -> None:
        nonlocal stream
        async with Fleet(1, ports=[port], speedup=4.0, log_dir=tmp_path,
                         params={"MIS_TAKEOFF_ALT": 4.0, "COM_OBL_RC_ACT": 5,
                                 "PWM_MAIN_FUNC9": 301}) as fleet:
            ap = fleet.vehicles[0].autopilot
            await asyncio.to_thread(g.wait_heartbeat)
            g.start_heartbeats(0.2)
            cmd = M.MAV_CMD_DO_SET_MODE
            custom = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
            # No setpoints yet: PX4 refuses the switch.
            res = await asyncio.to_thread(g.command, cmd, custom, *OFFBOARD)
            assert res != M.MAV_RESULT_ACCEPTED
            assert await asyncio.to_thread(g.command, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
            assert await asyncio.to_thread(g.command, M.MAV_CMD_NAV_TAKEOFF) == 0
            assert await fleet.run_until(lambda: ap.alt_rel_home_m > 3.5, 30)

            # DO_SET_SERVO: PX4 answers UNSUPPORTED. Light on (actuator set 1 = +1 drives
            # output 9 to 2000 us): the vehicle state, SERVO_OUTPUT_RAW, the log.
            res = await asyncio.to_thread(g.command, M.MAV_CMD_DO_SET_SERVO, 9, 1900)
            assert res == M.MAV_RESULT_UNSUPPORTED and not ap.light_on
            nan = math.nan
            res = await asyncio.to_thread(g.command, M.MAV_CMD_DO_SET_ACTUATOR, 1.0, nan, nan,
                                          nan, nan, nan, 0)
            assert res == M.MAV_RESULT_ACCEPTED and ap.light_on
            so = await asyncio.to_thread(g.recv, "SERVO_OUTPUT_RAW", 5.0,
                                         lambda m: m.servo9_raw == 2000)
            assert so is not None

            stream = SetpointStream(g)
            target_ned = (6.0, -4.0, -7.0)
            stream.msg = ("local", (POS_ONLY, *target_ned, 0, 0, 0, 0, 0, 0, 0, 0))
            await fleet.run_until(lambda: ap.t_s > 14.0, 10)  # let it stream a while
            res = await asyncio.to_thread(g.command, cmd, custom, *OFFBOARD)
            assert res == M.MAV_RESULT_ACCEPTED
            assert await fleet.run_until(
                lambda: np.linalg.norm(ap.pos_ned_m - np.array(target_ned)) < 0.3, 30)
            assert ap.mode.name == "OFFBOARD"

            # A global-int setpoint (AMSL altitude) 5 m north of home at 6 m above it.
            h_lat, h_lon, h_alt = ap.home
            lat, _, _ = ned2geodetic(5.0, 0.0, 0.0, h_lat, h_lon, h_alt)
            stream.msg = ("global", (POS_ONLY, round(lat * 1e7), round(h_lon * 1e7),
                                     h_alt + 6.0, 0, 0, 0, 0, 0, 0, 0, 0))
            assert await fleet.run_until(
                lambda: np.linalg.norm(ap.pos_ned_m - np.array([5.0, 0.0, -6.0])) < 0.3, 30)

            # The stream stops: after COM_OF_LOSS_T the failsafe (COM_OBL_RC_ACT 5: hold).
            stream.stop()
            t_stop = ap.t_s
            assert await fleet.run_until(lambda: ap.mode.name != "OFFBOARD", 20)
            assert ap.mode.name == "AUTO_LOITER"
            assert ap.t_s - t_stop < ap.params.get("COM_OF_LOSS_T") + 2.0

    try:
        asyncio.run(body())
    finally:
        if stream is not None:
            stream.stop()
        g.close()
    rows = read_flight_log(tmp_path / "vehicle_1.csv")
    assert {r["mode"] for r in rows} >= {"OFFBOARD", "AUTO_LOITER"}
    lit = [r for r in rows if r["light_on"] == "1"]
    assert lit and "9:2000" in lit[-1]["light_pwm"]
    assert not math.isnan(float(rows[-1]["lat_deg"]))
