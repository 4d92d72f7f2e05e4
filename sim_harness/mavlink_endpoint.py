"""The MAVLink face of one simulated PX4 vehicle (pymavlink, MAVLink 2, common dialect).

`VehicleEndpoint` turns an `Autopilot` (synchronous, virtual time) into what a ground station
sees of PX4 SITL: HEARTBEAT as MAV_AUTOPILOT_PX4 / MAV_TYPE_QUADROTOR with PX4's custom-mode
encoding (custom_mode = main << 16 | sub << 24) and the armed bit; telemetry streams; the
command, parameter, mission and offboard protocols; TIMESYNC; SYSTEM_TIME with a GPS-like unix
time. It owns no socket and no task: the fleet calls `receive(datagram)` for incoming data and
`after_step(events)` after every physics step; built messages go out through `send_bytes`.
Each message is built from the autopilot's state by `sim_harness.mavlink_messages`.

Timing. Streams are scheduled in *vehicle* time (like PX4 running sped up in lockstep): at
speedup K a 10 Hz stream sends 10·K messages per wall second. Protocol retries (mission
re-requests) run on the wall clock, because they answer the network. A stream samples the state
of the step on which it falls due, so its rate is exact up to the physics step (default 100 Hz).

Streams and default rates (Hz, vehicle time): HEARTBEAT 1, SYS_STATUS 1, EXTENDED_SYS_STATE 2,
GLOBAL_POSITION_INT / LOCAL_POSITION_NED / ATTITUDE `telemetry_hz` (default 10), VFR_HUD 4,
ALTITUDE 2, GPS_RAW_INT 2, BATTERY_STATUS 1 (battery_remaining -1 while the charge is unknown,
as in SYS_STATUS), HOME_POSITION 0.5, SYSTEM_TIME 1,
MISSION_CURRENT 1 (and on change), SERVO_OUTPUT_RAW 10 (PX4 SITL's onboard link; and on every
light change). ACTUATOR_OUTPUT_STATUS (the same 16 outputs, µs) is not streamed by default,
as PX4's stream tables have none: a client asks for it (SET_MESSAGE_INTERVAL, e.g. MAVSDK
`telemetry.set_rate_actuator_output_status`), then it also goes out on every light change.
Commands as PX4 answers them: DO_SET_ACTUATOR (187) and DO_CHANGE_SPEED (178) accepted;
DO_SET_SERVO (183, unless the vehicle accepts it), DO_SET_RELAY (181), DO_REPEAT_SERVO (184),
DO_SET_MISSION_CURRENT (224) UNSUPPORTED (the mission protocol's MISSION_SET_CURRENT works).
MAV_CMD_SET_MESSAGE_INTERVAL changes any of them (and starts others that have a builder:
also ATTITUDE_QUATERNION, GPS_GLOBAL_ORIGIN = home, AUTOPILOT_VERSION); MAV_CMD_REQUEST_MESSAGE
sends one at once.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from typing import Any

os.environ.setdefault("MAVLINK20", "1")

from pymavlink.dialects.v20 import common as mavlink

from sim_harness.geodesy import geodetic2ned
from sim_harness.mavlink_messages import (
    PX4_CAPABILITIES,
    MessageBuilders,
    default_rates_hz,
    px4_custom_mode,
)
from sim_harness.mission_protocol import MissionServer
from sim_harness.params_protocol import ParamServer

__all__ = ["PX4_CAPABILITIES", "VehicleEndpoint", "px4_custom_mode"]

M = mavlink
_TARGET_COMPONENTS = (0, 1, 190)  # broadcast, autopilot, mission planner
_FORCE_ARM_MAGIC = 21196
_INT32_MAX = 2**31 - 1
_UNSUPPORTED = M.MAV_RESULT_UNSUPPORTED
_ACCEPTED = M.MAV_RESULT_ACCEPTED


def _int(x: float, default: int = 0) -> int:
    """Command parameter as int; NaN / inf (MAVSDK leaves unused params NaN) -> default."""
    return int(x) if _finite(x) else default


def _finite(x: float) -> bool:
    return x is not None and math.isfinite(x)


class VehicleEndpoint:
    """MAVLink protocol handling and telemetry of one vehicle (see module docstring).

    Parameters: `autopilot` (sim_harness.autopilot.Autopilot), `send_bytes(data)` puts one
    datagram on the link, `wall_clock_s` is the monotonic wall clock for protocol timeouts,
    `unix_time_at_start_s` the GPS/unix time when vehicle time was 0 (SYSTEM_TIME, synchronized
    starts), `reject_mission` a fault that makes every upload end in MAV_MISSION_DENIED.
    """

    def __init__(
        self,
        autopilot: Any,
        send_bytes: Callable[[bytes], None],
        *,
        system_id: int,
        wall_clock_s: Callable[[], float],
        unix_time_at_start_s: float,
        component_id: int = M.MAV_COMP_ID_AUTOPILOT1,
        telemetry_hz: float = 10.0,
        reject_mission: bool = False,
    ) -> None:
        self.ap = autopilot
        self.system_id = system_id
        self.component_id = component_id
        self._send_bytes = send_bytes
        self._wall = wall_clock_s
        self.mav = M.MAVLink(None, srcSystem=system_id, srcComponent=component_id)
        self.mav.robust_parsing = True
        self.missions = MissionServer(
            self.mav, autopilot, self._send, wall_clock_s, reject=reject_mission
        )
        self.params = ParamServer(self.mav, autopilot.params, self._send)
        self.messages = MessageBuilders(self.mav, autopilot, system_id, unix_time_at_start_s)
        self._builders: dict[int, Callable[[], Any]] = self.messages.by_id()
        self.default_rates_hz: dict[int, float] = default_rates_hz(telemetry_hz)
        self._interval_s: dict[int, float] = {
            k: 1.0 / hz for k, hz in self.default_rates_hz.items() if hz > 0
        }
        self._next_due_s: dict[int, float] = dict.fromkeys(self._interval_s, 0.0)
        self._min_due_s = 0.0
        self._last_current_seq: int | None = None
        self.messages_sent = 0
        self.messages_received = 0
        self.gcs_heartbeats = 0
        self.command_log: list[tuple[int, int]] = []  # (command, result), for inspection
        self._after_ack: list[int] = []

    # --- output --------------------------------------------------------------------------
    def _send(self, msg: Any) -> None:
        self._send_bytes(msg.pack(self.mav))
        self.messages_sent += 1

    def send_now(self, msg_id: int) -> bool:
        """Build and send message `msg_id` at once; False if there is no builder for it."""
        build = self._builders.get(msg_id)
        if build is None:
            return False
        self._send(build())
        return True

    def statustext(self, text: str, severity: int = M.MAV_SEVERITY_INFO) -> None:
        self._send(self.mav.statustext_encode(severity, text.encode("ascii", "replace")[:50]))

    # --- per-step hook -----------------------------------------------------------------------
    def after_step(self, events: list[Any]) -> None:
        """Emit event messages of the last physics step, then the streams that fell due."""
        for ev in events:
            self._on_event(ev)
        seq = self.ap.mission_current_seq
        if seq != self._last_current_seq:
            self._last_current_seq = seq
            self.send_now(M.MAVLINK_MSG_ID_MISSION_CURRENT)
        self.missions.tick()
        t = self.ap.t_s
        if t + 1e-9 < self._min_due_s:
            return
        due = self._next_due_s
        for msg_id, interval in self._interval_s.items():
            if t + 1e-9 >= due[msg_id]:
                self.send_now(msg_id)
                nxt = due[msg_id] + interval
                due[msg_id] = nxt if nxt > t else t + interval
        self._min_due_s = min(due.values()) if due else math.inf

    def _on_event(self, ev: Any) -> None:
        kind = ev.kind
        if kind == "item_reached" and ev.seq is not None:
            self._send(self.mav.mission_item_reached_encode(ev.seq))
        elif kind == "current_changed":
            self._last_current_seq = self.ap.mission_current_seq
            self.send_now(M.MAVLINK_MSG_ID_MISSION_CURRENT)
        elif kind == "statustext" and ev.text:
            self.statustext(ev.text, ev.severity)
        elif kind in ("mode_changed", "armed", "disarmed"):
            self.send_now(M.MAVLINK_MSG_ID_HEARTBEAT)
        elif kind == "landed":
            self.send_now(M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE)
        elif kind == "light_changed":
            self.send_now(M.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW)
            if M.MAVLINK_MSG_ID_ACTUATOR_OUTPUT_STATUS in self._interval_s:
                self.send_now(M.MAVLINK_MSG_ID_ACTUATOR_OUTPUT_STATUS)

    # --- input -------------------------------------------------------------------------------
    def receive(self, data: bytes) -> None:
        """Parse one datagram and handle every message in it that is meant for this vehicle."""
        try:
            msgs = self.mav.parse_buffer(data) or []
        except M.MAVError:
            return
        for msg in msgs:
            if msg.get_type() == "BAD_DATA":
                continue
            self.messages_received += 1
            self.handle(msg)

    def _for_me(self, msg: Any) -> bool:
        ts = getattr(msg, "target_system", 0)
        tc = getattr(msg, "target_component", 0)
        return ts in (0, self.system_id) and tc in _TARGET_COMPONENTS

    def handle(self, msg: Any) -> None:
        kind = msg.get_type()
        if kind == "HEARTBEAT":
            if msg.type == M.MAV_TYPE_GCS:
                self.gcs_heartbeats += 1
                self.ap.gcs_heartbeat()
            return
        if kind == "TIMESYNC":
            if msg.tc1 == 0:
                self._send(self.mav.timesync_encode(int(self.ap.t_s * 1e9) + 1, msg.ts1))
            return
        if msg.get_srcSystem() == self.system_id or not self._for_me(msg):
            return
        if kind in ("COMMAND_LONG", "COMMAND_INT"):
            self._on_command(msg)
        elif kind == "GPS_RTCM_DATA":
            gnss = getattr(self.ap, "gnss", None)
            if gnss is not None:   # RTK corrections for the receiver (sim_harness.gnss)
                gnss.on_gps_rtcm_data(msg.flags, bytes(msg.data[: msg.len]))
        elif kind == "SET_POSITION_TARGET_LOCAL_NED":
            self._on_setpoint_local(msg)
        elif kind == "SET_POSITION_TARGET_GLOBAL_INT":
            self._on_setpoint_global(msg)
        elif self.missions.handle(msg):
            if kind == "MISSION_SET_CURRENT":
                self._last_current_seq = self.ap.mission_current_seq
                self.send_now(M.MAVLINK_MSG_ID_MISSION_CURRENT)
        else:
            self.params.handle(msg)

    # --- commands --------------------------------------------------------------------------
    def _on_command(self, msg: Any) -> None:
        cmd = msg.command
        p = [msg.param1, msg.param2, msg.param3, msg.param4]
        if msg.get_type() == "COMMAND_INT":  # x, y: int32; PX4 takes them as param5 / param6
            p += [float(msg.x), float(msg.y), msg.z]
        else:
            p += [msg.param5, msg.param6, msg.param7]
        if msg.get_type() == "COMMAND_INT":
            frame = msg.frame
            # x/y unset: INT32_MAX (MAVLink's "unused") or both 0 (older senders)
            unset = msg.x == _INT32_MAX or msg.y == _INT32_MAX or (msg.x == 0 and msg.y == 0)
            lat = math.nan if unset else msg.x * 1e-7
            lon = math.nan if unset else msg.y * 1e-7
            alt = msg.z
        else:
            frame = M.MAV_FRAME_GLOBAL
            lat, lon, alt = msg.param5, msg.param6, msg.param7
        self._after_ack: list[int] = []
        try:
            result = self._dispatch(cmd, p, lat, lon, alt, frame)
        except (ValueError, TypeError, OverflowError):
            result = M.MAV_RESULT_DENIED
        self.command_log.append((cmd, result))
        self._send(self.mav.command_ack_encode(
            cmd, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent()
        ))
        for msg_id in self._after_ack:  # requested messages follow their ACK, as on PX4
            self.send_now(msg_id)

    def _alt_amsl(self, alt: float, frame: int) -> float:
        if frame in (M.MAV_FRAME_GLOBAL_RELATIVE_ALT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT):
            return alt + self.ap.home[2]
        return alt

    def _dispatch(
        self, cmd: int, p: list[float], lat: float, lon: float, alt: float, frame: int
    ) -> int:
        ap = self.ap
        if cmd == M.MAV_CMD_COMPONENT_ARM_DISARM:
            return ap.arm(p[0] > 0.5, force=_int(p[1]) == _FORCE_ARM_MAGIC)
        if cmd == M.MAV_CMD_NAV_TAKEOFF:
            if _finite(alt):
                return ap.takeoff(self._alt_amsl(alt, frame) - ap.home[2])
            return ap.takeoff(None)
        if cmd == M.MAV_CMD_NAV_LAND:
            return ap.land()
        if cmd == M.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            return ap.return_to_launch()
        if cmd == M.MAV_CMD_DO_SET_MODE:
            if not _int(p[0]) & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
                return M.MAV_RESULT_DENIED
            return ap.set_mode(_int(p[1]), _int(p[2]))
        if cmd == M.MAV_CMD_MISSION_START:
            return ap.start_mission(_int(p[0]))
        if cmd == M.MAV_CMD_DO_REPOSITION:
            cur = (ap.lat_deg, ap.lon_deg, ap.alt_amsl_m)
            tgt_lat = lat if _finite(lat) else cur[0]
            tgt_lon = lon if _finite(lon) else cur[1]
            tgt_alt = self._alt_amsl(alt, frame) if _finite(alt) else cur[2]
            speed = p[0] if _finite(p[0]) and p[0] > 0 else None
            return ap.reposition(tgt_lat, tgt_lon, tgt_alt, speed)
        if cmd == M.MAV_CMD_DO_CHANGE_SPEED:
            if _finite(p[1]) and p[1] > 0:
                return ap.change_speed(p[1])
            # -1 (or 0) means "no change" (MAVLink spec); anything else is not a speed
            return _ACCEPTED if p[1] in (-1.0, 0.0) else M.MAV_RESULT_DENIED
        if cmd == M.MAV_CMD_DO_SET_SERVO:
            return ap.set_servo(_int(p[0]), _int(p[1]))
        if cmd == M.MAV_CMD_DO_SET_ACTUATOR:
            return ap.set_actuator(p[:6], p[6] if _finite(p[6]) else 0.0)
        if cmd == M.MAV_CMD_SET_MESSAGE_INTERVAL:
            return self._set_interval(_int(p[0], -1), p[1] if _finite(p[1]) else 0.0)
        if cmd == M.MAV_CMD_REQUEST_MESSAGE:
            return self._request(_int(p[0], -1))
        if cmd == M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            return self._request(M.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
        if cmd == M.MAV_CMD_GET_HOME_POSITION:
            return self._request(M.MAVLINK_MSG_ID_HOME_POSITION)
        return _UNSUPPORTED

    def _request(self, msg_id: int) -> int:
        if msg_id not in self._builders:
            return _UNSUPPORTED
        self._after_ack.append(msg_id)
        return _ACCEPTED

    def _set_interval(self, msg_id: int, interval_us: float) -> int:
        if msg_id not in self._builders:
            return _UNSUPPORTED
        if interval_us == 0:  # back to the default rate
            hz = self.default_rates_hz.get(msg_id, 0.0)
            interval_s = 1.0 / hz if hz > 0 else -1.0
        elif interval_us < 0:
            interval_s = -1.0
        else:
            interval_s = interval_us * 1e-6
        if interval_s <= 0:
            self._interval_s.pop(msg_id, None)
            self._next_due_s.pop(msg_id, None)
        else:
            self._interval_s[msg_id] = interval_s
            self._next_due_s[msg_id] = self.ap.t_s
        self._min_due_s = min(self._next_due_s.values()) if self._next_due_s else math.inf
        return _ACCEPTED

    @property
    def stream_rates_hz(self) -> dict[int, float]:
        """Current stream rates, {message id: Hz of vehicle time}."""
        return {k: 1.0 / v for k, v in self._interval_s.items()}

    # --- offboard -----------------------------------------------------------------------------
    @staticmethod
    def _unpack_setpoint(msg: Any, pos: tuple[float, float, float] | None) -> dict[str, Any]:
        mask = msg.type_mask
        out: dict[str, Any] = {}
        if pos is not None and not mask & 0b111:
            out["pos_ned_m"] = pos
        if not mask & 0b111000:
            out["vel_ned_m_s"] = (msg.vx, msg.vy, msg.vz)
        if not mask & 0b111000000 and not mask & 512:  # bit 9: afx.. are forces: unsupported
            out["acc_ned_m_s2"] = (msg.afx, msg.afy, msg.afz)
        if not mask & 1024:
            out["yaw_rad"] = msg.yaw
        return out

    def _on_setpoint_local(self, msg: Any) -> None:
        if msg.coordinate_frame not in (M.MAV_FRAME_LOCAL_NED, M.MAV_FRAME_LOCAL_OFFSET_NED):
            return
        pos = (msg.x, msg.y, msg.z)
        if msg.coordinate_frame == M.MAV_FRAME_LOCAL_OFFSET_NED:
            n, e, d = (float(v) for v in self.ap.pos_ned_m)
            pos = (n + msg.x, e + msg.y, d + msg.z)
        self.ap.offboard_setpoint(**self._unpack_setpoint(msg, pos))

    def _on_setpoint_global(self, msg: Any) -> None:
        frame = msg.coordinate_frame
        if frame not in (M.MAV_FRAME_GLOBAL_INT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                         M.MAV_FRAME_GLOBAL, M.MAV_FRAME_GLOBAL_RELATIVE_ALT):
            return
        pos = None
        if not msg.type_mask & 0b111:
            h_lat, h_lon, h_alt = self.ap.home
            pos = geodetic2ned(msg.lat_int * 1e-7, msg.lon_int * 1e-7,
                               self._alt_amsl(msg.alt, frame), h_lat, h_lon, h_alt)
        self.ap.offboard_setpoint(**self._unpack_setpoint(msg, pos))
