"""A PX4 vehicle over MAVLink through pymavlink: `MavlinkLink` implements `VehicleLink` like
`PX4Link`, for swarms larger than MAVSDK serves in one process (`links.mavlink_network` says why
and how the messages move; `px4.px4_links` picks).

This module: the connection (the first autopilot heartbeat on the link's port, or the one with
the expected system id; the streams asked for: `mavlink_telemetry`), commands (COMMAND_LONG /
COMMAND_INT, sent again every `COMMAND_RESEND_S` until COMMAND_ACK or the time-out; PX4 custom
modes through MAV_CMD_DO_SET_MODE, as MAVSDK sets them), offboard setpoints (repeated at 20 Hz by
the network's tick while no new one comes, as MAVSDK's offboard plugin does) and RTCM. Telemetry
and the request/answer protocols are mixins: `mavlink_telemetry`, `mavlink_transfers`.

Frames as `PX4Link`'s: positions WGS84 and ENU metres from `enu_origin`; offboard setpoints ENU
metres from `enu_origin`, sent in PX4's local NED (origin: GPS_GLOBAL_ORIGIN if the vehicle sent
one, else its home). Every step raises a `LinkError` subclass naming the vehicle and the step.
"""

from __future__ import annotations

import asyncio
import contextlib
import math
import time
from collections.abc import Callable
from typing import Any

import pymap3d
from pymavlink.dialects.v20 import common as mavlink

from gcs_plugin.errors import CommandDenied, LinkError, LinkTimeout
from gcs_plugin.links.mavlink_network import MavlinkNetwork, MavlinkPort
from gcs_plugin.links.mavlink_telemetry import UNUSED_STREAMS, MavlinkTelemetry
from gcs_plugin.links.mavlink_transfers import MavlinkTransfers
from mission.model import GeoPoint

COMMAND_RESEND_S = 1.0
#: no autopilot heartbeat for this long: the link is lost (MAVSDK's is_connected turns false)
LINK_LOST_S = 3.0
SETPOINT_REPEAT_S = 0.05
#: the light's confirmation (ACTUATOR_OUTPUT_STATUS): at the position rate it was as many
#: messages as the positions (167,000 of 620,000 in a 300-vehicle flight); PX4 (and the sim)
#: also send it when an output changes
LIGHT_STATUS_HZ = 2.0
_DENIED = {mavlink.MAV_RESULT_DENIED: "COMMAND_DENIED",
           mavlink.MAV_RESULT_TEMPORARILY_REJECTED: "TEMPORARILY_REJECTED",
           mavlink.MAV_RESULT_UNSUPPORTED: "UNSUPPORTED", mavlink.MAV_RESULT_FAILED: "FAILED"}
_MODES = {"hold": (4, 3), "mission": (4, 4), "offboard": (6, 0)}
_NAN = math.nan
RTCM_FRAGMENT_BYTES = 180


def link_name(system_id: int | None, network: int, url: str) -> str:
    """"px4:<id>" on network 0 (as PX4Link names it), "px4:net<N>:<id>" on the others."""
    if system_id is None:
        return f"px4@{url}"
    return f"px4:{system_id}" if network == 0 else f"px4:net{network}:{system_id}"


class MavlinkLink(MavlinkTelemetry, MavlinkTransfers):
    """A PX4 vehicle on one port of a `MavlinkNetwork` (module docstring)."""

    def __init__(self, url: str, *, system_id: int | None = None, name: str | None = None,
                 network: MavlinkNetwork | None = None, enu_origin: GeoPoint | None = None,
                 telemetry_rate_hz: float = 10.0, light_output: int | None = None,
                 light_on_above_us: float = 1500.0, light_set: int = 1,
                 clock: Callable[[], float] = time.time) -> None:
        self.url = url
        self._net = network if network is not None else MavlinkNetwork()
        self._net.attach(self)
        self.network = self._net.network
        self._expected_system_id = system_id
        self.system_id = system_id or 0
        self.name = name or link_name(system_id, self.network, url)
        self._fixed_name = name is not None
        self.enu_origin = enu_origin
        self._telemetry_rate_hz = telemetry_rate_hz
        self._light_output = light_output
        self._light_on_above_us = light_on_above_us
        self._light_set = light_set
        self._clock = clock
        self._port: MavlinkPort | None = None
        self._home: GeoPoint | None = None
        self._local_origin: GeoPoint | None = None
        self._connected = False
        self._mission_total = 0
        self.last_heard_s: float | None = None
        self.last_heartbeat_s: float | None = None
        self.upload_attempts = 3
        self.transfer_retries = 0
        self._acks: dict[int, asyncio.Future] = {}
        self._command_locks: dict[int, asyncio.Lock] = {}
        self._setpoint: Any = None
        self._setpoint_sent_s = 0.0
        self._rtcm_seq = 0

    # ----------------------------------------------------------------- connection
    async def connect(self, timeout_s: float = 20.0) -> None:
        """Open the port and wait for the vehicle's autopilot heartbeat (idempotent: once its
        system id is claimed the link stays on it, heard or not)."""
        if self._port is not None:
            return
        loop = asyncio.get_running_loop()
        port = await self._net.open(self.url)
        found: asyncio.Future = loop.create_future()
        self._start_streams(loop)
        self._start_transfers()

        def take(sid: int) -> bool:
            if found.done() or (self._expected_system_id not in (None, sid)) \
                    or sid in port.handlers:
                return False
            port.claim(sid, self._on_message)
            found.set_result(sid)
            return True

        port.waiting.append(take)
        try:
            sid = await asyncio.wait_for(found, timeout_s)
        except TimeoutError:
            raise LinkTimeout(self.name, "connect", timeout_s) from None
        finally:
            if take in port.waiting:
                port.waiting.remove(take)
        self._port, self.system_id = port, sid
        if not self._fixed_name:
            self.name = link_name(sid, self.network, self.url)
        self._net.add(self)
        await self._set_rates()

    async def _set_rates(self) -> None:
        """The telemetry streams this link reads, and the unused ones off (a refusal is
        ignored: the default rate stays)."""
        hz = self._telemetry_rate_hz
        wanted = [(mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, 1e6 / hz)]
        if self._light_output is not None:
            light_hz = min(hz, LIGHT_STATUS_HZ)
            wanted.append((mavlink.MAVLINK_MSG_ID_ACTUATOR_OUTPUT_STATUS, 1e6 / light_hz))
        wanted += [(m, -1.0) for m in UNUSED_STREAMS]
        for msg_id, interval_us in wanted:
            with contextlib.suppress(LinkError):
                await self._command("set rate", mavlink.MAV_CMD_SET_MESSAGE_INTERVAL,
                                    (msg_id, interval_us), 3.0)

    async def close(self) -> None:
        """Release the port; the network closes its sockets with its last link."""
        self._setpoint = None
        if self._port is not None:
            self._port.release(self.system_id)
        self._port = None
        self._connected = False
        self._net.detach(self)

    def _require(self, step: str) -> None:
        if self._port is None:
            raise LinkError(self.name, step, "not connected (call connect() first)")

    def _send(self, msg) -> None:
        if self._port is None or not self._port.send(msg):
            raise LinkError(self.name, "send", "no route to the vehicle")

    def _on_message(self, msg: Any) -> None:
        kind = msg.get_type()
        if self._on_telemetry(kind, msg) or self._on_transfer_message(kind, msg):
            return
        if kind == "COMMAND_ACK":
            fut = self._acks.get(msg.command)
            if fut is not None and not fut.done() and msg.result != mavlink.MAV_RESULT_IN_PROGRESS:
                fut.set_result(msg.result)

    def tick(self, now: float) -> None:
        """Called by the network at 20 Hz: repeat the offboard setpoint, notice a lost link."""
        if self._setpoint is not None and now - self._setpoint_sent_s >= SETPOINT_REPEAT_S:
            self._setpoint_sent_s = now
            self._port.send(self._setpoint)
        if self._connected and self.last_heartbeat_s is not None and \
                self._clock() - self.last_heartbeat_s > LINK_LOST_S:
            self._connected = False
            self.connected_hub.publish(False)

    # ----------------------------------------------------------------- commands
    async def _command(self, step: str, command: int, params: tuple = (),
                       timeout_s: float = 10.0, *, frame: int | None = None) -> None:
        """COMMAND_LONG (or COMMAND_INT with `frame`: params 5, 6 are lat/lon degrees), sent
        again every COMMAND_RESEND_S until its COMMAND_ACK; CommandDenied when refused."""
        self._require(step)
        p = [float(v) for v in params] + [_NAN] * (7 - len(params))
        loop = asyncio.get_running_loop()
        deadline = loop.time() + timeout_s
        lock = self._command_locks.setdefault(command, asyncio.Lock())
        async with lock:  # one command of a kind at a time per vehicle: ACKs name only that
            fut = self._acks[command] = loop.create_future()
            try:
                result = await self._await_ack(step, fut, command, p, frame, deadline,
                                               timeout_s)
            finally:
                del self._acks[command]
        if result == mavlink.MAV_RESULT_ACCEPTED:
            return
        if result in _DENIED:
            raise CommandDenied(self.name, step, _DENIED[result])
        raise LinkError(self.name, step, f"MAV_RESULT {result}")

    async def _await_ack(self, step, fut, command, p, frame, deadline, timeout_s) -> int:
        loop = asyncio.get_running_loop()
        confirmation = 0
        while True:
            self._send(self._command_message(command, p, frame, confirmation))
            confirmation += 1
            try:
                return await asyncio.wait_for(asyncio.shield(fut), max(0.0, min(
                    COMMAND_RESEND_S, deadline - loop.time())))
            except TimeoutError:
                if loop.time() >= deadline:
                    raise LinkTimeout(self.name, step, timeout_s) from None

    def _command_message(self, command: int, p: list[float], frame: int | None,
                         confirmation: int):
        sid = self.system_id
        if frame is None:
            return mavlink.MAVLink_command_long_message(sid, 1, command, min(confirmation, 255),
                                                        *p)
        x = 0x7FFFFFFF if math.isnan(p[4]) else round(p[4] * 1e7)
        y = 0x7FFFFFFF if math.isnan(p[5]) else round(p[5] * 1e7)
        return mavlink.MAVLink_command_int_message(sid, 1, frame, command, 0, 0, *p[:4], x, y,
                                                   p[6])

    async def _set_mode(self, step: str, mode: str, timeout_s: float) -> None:
        main, sub = _MODES[mode]
        await self._command(step, mavlink.MAV_CMD_DO_SET_MODE,
                            (mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, main, sub), timeout_s)

    async def arm(self, timeout_s: float = 10.0) -> None:
        await self._command("arm", mavlink.MAV_CMD_COMPONENT_ARM_DISARM, (1,), timeout_s)

    async def disarm(self, timeout_s: float = 10.0) -> None:
        await self._command("disarm", mavlink.MAV_CMD_COMPONENT_ARM_DISARM, (0,), timeout_s)

    async def takeoff(self, alt_rel_home_m: float, timeout_s: float = 30.0) -> None:
        """Take off to `alt_rel_home_m`: MIS_TAKEOFF_ALT set and read back (as `PX4Link`),
        then MAV_CMD_NAV_TAKEOFF with the position left to PX4 (NaN)."""
        want = float(alt_rel_home_m)
        for _ in range(3):
            await self.set_param("MIS_TAKEOFF_ALT", want, timeout_s)
            if abs(await self.get_param("MIS_TAKEOFF_ALT", timeout_s) - want) <= 0.01:
                break
        else:
            raise LinkError(self.name, "takeoff", f"MIS_TAKEOFF_ALT did not keep {want:.2f} m")
        await self._command("takeoff", mavlink.MAV_CMD_NAV_TAKEOFF, (), timeout_s)

    async def start_mission(self, at_unix_s: float | None = None, timeout_s: float = 10.0) -> None:
        """Start (or go on with) the uploaded mission: AUTO.MISSION, at `at_unix_s` if given."""
        if at_unix_s is not None:
            delay = at_unix_s - self._clock()
            if delay > 0:
                await asyncio.sleep(delay)
        await self._set_mode("start_mission", "mission", timeout_s)

    async def resume(self, timeout_s: float = 10.0) -> None:
        await self.start_mission(None, timeout_s)

    async def hold(self, timeout_s: float = 10.0) -> None:
        await self._set_mode("hold", "hold", timeout_s)

    async def land(self, timeout_s: float = 10.0) -> None:
        await self._command("land", mavlink.MAV_CMD_NAV_LAND, (), timeout_s)

    async def return_to_launch(self, timeout_s: float = 10.0) -> None:
        await self._command("return_to_launch", mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH, (),
                            timeout_s)

    async def goto(self, target: GeoPoint, yaw_deg: float = 0.0, timeout_s: float = 10.0) -> None:
        await self._command("goto", mavlink.MAV_CMD_DO_REPOSITION,
                            (-1, mavlink.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE, 0, yaw_deg,
                             target.lat_deg, target.lon_deg, target.alt_amsl_m), timeout_s,
                            frame=mavlink.MAV_FRAME_GLOBAL_INT)

    async def set_light(self, on: bool, color_rgb: tuple[int, int, int] | None = None,
                        rgb_sets: tuple[int, int, int] | None = None,
                        timeout_s: float = 5.0) -> None:
        """Light on/off through MAV_CMD_DO_SET_ACTUATOR, as `PX4Link.set_light`."""
        values = [(self._light_set, 1.0 if on else -1.0)]
        for s, c in zip(rgb_sets or (), color_rgb or (0, 0, 0), strict=False):
            values.append((s, -1.0 + 2.0 * c / 255.0 if on else -1.0))
        for index, value in values:
            p = [_NAN] * 6
            p[(index - 1) % 6] = value
            await self._command("light", mavlink.MAV_CMD_DO_SET_ACTUATOR,
                                (*p, (index - 1) // 6), timeout_s)

    # ----------------------------------------------------------------- offboard
    async def local_origin(self, timeout_s: float = 3.0) -> GeoPoint:
        """PX4's local NED origin: its home (this link does not ask for GPS_GLOBAL_ORIGIN; PX4
        and the simulated vehicles set both at the same place before take-off)."""
        if self._local_origin is None:
            self._local_origin = await self.home()
        return self._local_origin

    async def set_position_setpoint(self, pos_enu_m, vel_enu_m_s=None, acc_enu_m_s2=None,
                                    yaw_deg: float = 0.0) -> None:
        """One offboard setpoint (ENU metres from `enu_origin`), repeated until the next."""
        self._require("set_position_setpoint")
        origin = self.enu_origin or await self.home()
        local = await self.local_origin()
        lat, lon, alt = pymap3d.enu2geodetic(*pos_enu_m, origin.lat_deg, origin.lon_deg,
                                             origin.alt_amsl_m)
        n, e, d = pymap3d.geodetic2ned(lat, lon, alt, local.lat_deg, local.lon_deg,
                                       local.alt_amsl_m)
        mask = 0b111111000 if vel_enu_m_s is None else 0b111000000
        vel = (0.0, 0.0, 0.0) if vel_enu_m_s is None else \
            (vel_enu_m_s[1], vel_enu_m_s[0], -vel_enu_m_s[2])
        acc = (0.0, 0.0, 0.0)
        if vel_enu_m_s is not None and acc_enu_m_s2 is not None:
            mask = 0
            acc = (acc_enu_m_s2[1], acc_enu_m_s2[0], -acc_enu_m_s2[2])
        self._setpoint = mavlink.MAVLink_set_position_target_local_ned_message(
            0, self.system_id, 1, mavlink.MAV_FRAME_LOCAL_NED, mask | 0b100000000000,
            float(n), float(e), float(d), *vel, *acc, math.radians(yaw_deg or 0.0), 0.0)
        self._setpoint_sent_s = asyncio.get_running_loop().time()
        self._send(self._setpoint)

    async def start_offboard(self, timeout_s: float = 10.0) -> None:
        """Switch to OFFBOARD; a setpoint must be streaming first (as MAVSDK requires)."""
        self._require("start_offboard")
        if self._setpoint is None:
            raise CommandDenied(self.name, "start_offboard", "NO_SETPOINT_SET")
        await self._set_mode("start_offboard", "offboard", timeout_s)

    async def stop_offboard(self, timeout_s: float = 10.0) -> None:
        """Leave OFFBOARD for HOLD and stop repeating the setpoint (as MAVSDK's stop)."""
        self._require("stop_offboard")
        await self._set_mode("stop_offboard", "hold", timeout_s)
        self._setpoint = None

    # ----------------------------------------------------------------- RTCM corrections
    def send_rtcm(self, frame: bytes) -> int:
        """RTCM3 bytes as GPS_RTCM_DATA: up to 4 fragments of 180 bytes per sequence id, as the
        MAVLink definition says; longer frames in several sequences. Returns the sequences."""
        self._require("send_rtcm")
        calls = 0
        for i in range(0, len(frame), 4 * RTCM_FRAGMENT_BYTES):
            chunk = frame[i:i + 4 * RTCM_FRAGMENT_BYTES]
            parts = [chunk[j:j + RTCM_FRAGMENT_BYTES]
                     for j in range(0, len(chunk), RTCM_FRAGMENT_BYTES)]
            seq = self._rtcm_seq = (self._rtcm_seq + 1) % 32
            for k, part in enumerate(parts):
                flags = (1 if len(parts) > 1 else 0) | (k << 1) | (seq << 3)
                self._send(mavlink.MAVLink_gps_rtcm_data_message(
                    flags, len(part), part.ljust(RTCM_FRAGMENT_BYTES, b"\0")))
            calls += 1
        return calls
