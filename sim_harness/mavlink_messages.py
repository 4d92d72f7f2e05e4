"""What one simulated PX4 vehicle sends: a builder for each MAVLink message, default rates.

`MessageBuilders(mav, autopilot, system_id, unix_time_at_start_s)` encodes each telemetry
message from the autopilot's state at the moment it is called (HEARTBEAT with PX4's custom-mode
encoding, SYS_STATUS, positions, attitude, GPS, battery, home, SYSTEM_TIME, mission current,
servo/actuator outputs, AUTOPILOT_VERSION); `by_id()` maps message ids to them and
`default_rates_hz(telemetry_hz)` gives PX4's default stream rates. The endpoint
(`sim_harness.mavlink_endpoint`) schedules and sends them; this module keeps no schedule.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from typing import Any

os.environ.setdefault("MAVLINK20", "1")

from pymavlink.dialects.v20 import common as mavlink

__all__ = ["PX4_CAPABILITIES", "MessageBuilders", "default_rates_hz", "px4_custom_mode"]

M = mavlink
PX4_CAPABILITIES = (
    M.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT
    | M.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
    | M.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    | M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    | M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
    | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
    | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT
    | M.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    | M.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE
    | M.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY
)
# PX4 v1.15.0, FIRMWARE_VERSION_TYPE_OFFICIAL (255) in the lowest byte.
PX4_FLIGHT_SW_VERSION = (1 << 24) | (15 << 16) | (0 << 8) | 255
_SENSORS = (
    M.MAV_SYS_STATUS_SENSOR_3D_GYRO | M.MAV_SYS_STATUS_SENSOR_3D_ACCEL
    | M.MAV_SYS_STATUS_SENSOR_3D_MAG | M.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
    | M.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL | M.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
    | M.MAV_SYS_STATUS_SENSOR_YAW_POSITION | M.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
    | M.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL | M.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
    | M.MAV_SYS_STATUS_SENSOR_BATTERY
)
_GPS_BIT = M.MAV_SYS_STATUS_SENSOR_GPS
_PREARM_BIT = M.MAV_SYS_STATUS_PREARM_CHECK


def px4_custom_mode(main: int, sub: int) -> int:
    """PX4's HEARTBEAT.custom_mode: main mode in byte 2, sub mode in byte 3."""
    return (main << 16) | (sub << 24)


def _rint(x: float) -> int:
    """Nearest integer (half up) as a Python int, also for numpy floats."""
    return math.floor(x + 0.5)


def _battery_remaining_pct(ap: Any) -> int:
    """SYS_STATUS / BATTERY_STATUS battery_remaining: percent 0..100, or -1 (MAVLink: the
    autopilot does not estimate the remaining charge) while the charge is unknown."""
    if not ap.battery_remaining_known:
        return -1
    return max(0, min(100, _rint(ap.battery_remaining_frac * 100)))


def default_rates_hz(telemetry_hz: float) -> dict[int, float]:
    """PX4's default stream rates, {message id: Hz of vehicle time} (module docstring)."""
    return {
        M.MAVLINK_MSG_ID_HEARTBEAT: 1.0,
        M.MAVLINK_MSG_ID_SYS_STATUS: 1.0,
        M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 2.0,
        M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: telemetry_hz,
        M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: telemetry_hz,
        M.MAVLINK_MSG_ID_ATTITUDE: telemetry_hz,
        M.MAVLINK_MSG_ID_VFR_HUD: 4.0,
        M.MAVLINK_MSG_ID_ALTITUDE: 2.0,
        M.MAVLINK_MSG_ID_GPS_RAW_INT: 2.0,
        M.MAVLINK_MSG_ID_BATTERY_STATUS: 1.0,
        M.MAVLINK_MSG_ID_HOME_POSITION: 0.5,
        M.MAVLINK_MSG_ID_SYSTEM_TIME: 1.0,
        M.MAVLINK_MSG_ID_MISSION_CURRENT: 1.0,
        M.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW: 10.0,
    }


class MessageBuilders:
    """Builds each message from `autopilot`'s current state, packed by `mav`'s sequence."""

    def __init__(self, mav: Any, autopilot: Any, system_id: int,
                 unix_time_at_start_s: float) -> None:
        self.mav = mav
        self.ap = autopilot
        self.system_id = system_id
        self._unix0 = float(unix_time_at_start_s)

    def by_id(self) -> dict[int, Callable[[], Any]]:
        """{message id: builder} for every message this vehicle can send."""
        return {
            M.MAVLINK_MSG_ID_HEARTBEAT: self.heartbeat,
            M.MAVLINK_MSG_ID_SYS_STATUS: self.sys_status,
            M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: self.extended_sys_state,
            M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: self.global_position_int,
            M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: self.local_position_ned,
            M.MAVLINK_MSG_ID_ATTITUDE: self.attitude,
            M.MAVLINK_MSG_ID_VFR_HUD: self.vfr_hud,
            M.MAVLINK_MSG_ID_ALTITUDE: self.altitude,
            M.MAVLINK_MSG_ID_GPS_RAW_INT: self.gps_raw_int,
            M.MAVLINK_MSG_ID_BATTERY_STATUS: self.battery_status,
            M.MAVLINK_MSG_ID_HOME_POSITION: self.home_position,
            M.MAVLINK_MSG_ID_SYSTEM_TIME: self.system_time,
            M.MAVLINK_MSG_ID_MISSION_CURRENT: self.mission_current,
            M.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW: self.servo_output_raw,
            M.MAVLINK_MSG_ID_ACTUATOR_OUTPUT_STATUS: self.actuator_output_status,
            M.MAVLINK_MSG_ID_AUTOPILOT_VERSION: self.autopilot_version,
            M.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN: self.gps_global_origin,
            M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: self.attitude_quaternion,
        }

    def _boot_ms(self) -> int:
        return int(self.ap.t_s * 1000.0) & 0xFFFFFFFF

    def heartbeat(self) -> Any:
        ap = self.ap
        main, sub = ap.mode.value
        base = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        if main in (3, 4, 6):  # position, auto, offboard: stabilized + guided
            base |= M.MAV_MODE_FLAG_STABILIZE_ENABLED | M.MAV_MODE_FLAG_GUIDED_ENABLED
        if main == 4:
            base |= M.MAV_MODE_FLAG_AUTO_ENABLED
        if ap.armed:
            base |= M.MAV_MODE_FLAG_SAFETY_ARMED
        status = M.MAV_STATE_ACTIVE if ap.armed else M.MAV_STATE_STANDBY
        return self.mav.heartbeat_encode(
            M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4, base, px4_custom_mode(main, sub), status
        )

    def sys_status(self) -> Any:
        ap = self.ap
        present = _SENSORS | _GPS_BIT
        health = _SENSORS if ap.sensors_healthy else 0
        if ap.gps_fix_type >= 3:
            health |= _GPS_BIT
        if ap.sensors_healthy and ap.gps_fix_type >= 3:
            health |= _PREARM_BIT
        return self.mav.sys_status_encode(
            present, present, health, 250, int(ap.battery_voltage_v * 1000), -1,
            _battery_remaining_pct(ap), 0, 0, 0, 0, 0, 0,
        )

    def extended_sys_state(self) -> Any:
        return self.mav.extended_sys_state_encode(
            M.MAV_VTOL_STATE_UNDEFINED, int(self.ap.landed_state)
        )

    def global_position_int(self) -> Any:
        ap = self.ap
        vn, ve, vd = (float(v) for v in ap.vel_ned_m_s)
        return self.mav.global_position_int_encode(
            self._boot_ms(), _rint(ap.lat_deg * 1e7), _rint(ap.lon_deg * 1e7),
            _rint(ap.alt_amsl_m * 1000), _rint(ap.alt_rel_home_m * 1000),
            _rint(vn * 100), _rint(ve * 100), _rint(vd * 100),
            _rint(ap.heading_deg * 100) % 36000,
        )

    def local_position_ned(self) -> Any:
        n, e, d = (float(v) for v in self.ap.pos_ned_m)
        vn, ve, vd = (float(v) for v in self.ap.vel_ned_m_s)
        return self.mav.local_position_ned_encode(self._boot_ms(), n, e, d, vn, ve, vd)

    def attitude(self) -> Any:
        ap = self.ap
        return self.mav.attitude_encode(
            self._boot_ms(), ap.roll_rad, ap.pitch_rad, ap.yaw_rad,
            getattr(ap, "rollspeed_rad_s", 0.0), getattr(ap, "pitchspeed_rad_s", 0.0),
            getattr(ap, "yawspeed_rad_s", 0.0),
        )

    def attitude_quaternion(self) -> Any:
        ap = self.ap
        cr, sr = math.cos(ap.roll_rad / 2), math.sin(ap.roll_rad / 2)
        cp, sp = math.cos(ap.pitch_rad / 2), math.sin(ap.pitch_rad / 2)
        cy, sy = math.cos(ap.yaw_rad / 2), math.sin(ap.yaw_rad / 2)
        # Hamilton quaternion (w, x, y, z), body FRD -> NED, from ZYX Euler angles
        return self.mav.attitude_quaternion_encode(
            self._boot_ms(), cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy,
            getattr(ap, "rollspeed_rad_s", 0.0), getattr(ap, "pitchspeed_rad_s", 0.0),
            getattr(ap, "yawspeed_rad_s", 0.0),
        )

    def gps_global_origin(self) -> Any:
        """The local NED frame's origin; the simulated EKF's origin is home."""
        lat, lon, alt = self.ap.home
        return self.mav.gps_global_origin_encode(
            _rint(lat * 1e7), _rint(lon * 1e7), _rint(alt * 1000), int(self.ap.t_s * 1e6)
        )

    def vfr_hud(self) -> Any:
        ap = self.ap
        vn, ve, vd = (float(v) for v in ap.vel_ned_m_s)
        gs = math.hypot(vn, ve)
        throttle = 50 if ap.in_air else 0
        return self.mav.vfr_hud_encode(
            gs, gs, _rint(ap.heading_deg) % 360, throttle, ap.alt_amsl_m, -vd
        )

    def altitude(self) -> Any:
        ap = self.ap
        d = float(ap.pos_ned_m[2])
        return self.mav.altitude_encode(
            int(ap.t_s * 1e6), ap.alt_amsl_m, ap.alt_amsl_m, -d, ap.alt_rel_home_m,
            math.nan, math.nan,
        )

    def gps_raw_int(self) -> Any:
        ap = self.ap
        vn, ve, _ = (float(v) for v in ap.vel_ned_m_s)
        cog = (math.degrees(math.atan2(ve, vn)) % 360.0) if math.hypot(vn, ve) > 0.1 else 0.0
        eph = int(min(ap.gps_eph_m * 100, 65534))
        has_fix = ap.gps_fix_type >= 2
        return self.mav.gps_raw_int_encode(
            int(self._unix0 * 1e6 + ap.t_s * 1e6), int(ap.gps_fix_type),
            _rint(ap.lat_deg * 1e7) if has_fix else 0,
            _rint(ap.lon_deg * 1e7) if has_fix else 0,
            _rint(ap.alt_amsl_m * 1000) if has_fix else 0,
            eph, eph, int(math.hypot(vn, ve) * 100), int(cog * 100) % 36000,
            int(ap.gps_satellites),
        )

    def battery_status(self) -> Any:
        ap = self.ap
        voltages = [min(int(ap.battery_voltage_v * 1000), 65534)] + [65535] * 9
        return self.mav.battery_status_encode(
            0, M.MAV_BATTERY_FUNCTION_ALL, M.MAV_BATTERY_TYPE_LIPO, 32767, voltages, -1, -1, -1,
            _battery_remaining_pct(ap),
        )

    def home_position(self) -> Any:
        lat, lon, alt = self.ap.home
        return self.mav.home_position_encode(
            _rint(lat * 1e7), _rint(lon * 1e7), _rint(alt * 1000),
            0.0, 0.0, 0.0, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, int(self.ap.t_s * 1e6),
        )

    def system_time(self) -> Any:
        return self.mav.system_time_encode(
            int((self._unix0 + self.ap.t_s) * 1e6), self._boot_ms()
        )

    def mission_current(self) -> Any:
        ap = self.ap
        total = len(ap.get_items(0))
        seq = ap.mission_current_seq
        in_mission = ap.mode.name == "AUTO_MISSION"
        if total == 0:
            state = M.MISSION_STATE_NO_MISSION
        elif seq >= total or getattr(ap, "mission_finished", False):
            state = M.MISSION_STATE_COMPLETE
        elif in_mission:
            state = M.MISSION_STATE_ACTIVE
        elif seq > 0:
            state = M.MISSION_STATE_PAUSED
        else:
            state = M.MISSION_STATE_NOT_STARTED
        return self.mav.mission_current_encode(
            max(0, min(seq, 0xFFFF)), total, state, 1 if in_mission else 0
        )

    def servo_output_raw(self) -> Any:
        ap = self.ap
        servos = [max(0, min(int(v), 65535)) for v in ap.outputs_us]
        return self.mav.servo_output_raw_encode(int(ap.t_s * 1e6) & 0xFFFFFFFF, 0, *servos)

    def actuator_output_status(self) -> Any:
        """PX4's ACTUATOR_OUTPUT_STATUS: the MAIN outputs' values (µs), `active` = 16."""
        outs = [float(v) for v in self.ap.outputs_us]
        return self.mav.actuator_output_status_encode(
            int(self.ap.t_s * 1e6), len(outs), outs + [0.0] * (32 - len(outs))
        )

    def autopilot_version(self) -> Any:
        uid = 0x5349_4D00_0000_0000 | self.system_id  # "SIM" + system id
        return self.mav.autopilot_version_encode(
            PX4_CAPABILITIES, PX4_FLIGHT_SW_VERSION, 0, 0, 0,
            [0] * 8, [0] * 8, [0] * 8, 0, 0, uid,
        )
