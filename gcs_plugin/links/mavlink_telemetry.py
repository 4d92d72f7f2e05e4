"""What a pymavlink `MavlinkLink` (`links.mavlink_link`) hears: the vehicle's messages turned into
the link's streams, the same `Broadcast` hubs and samples as `PX4Link`'s (`px4_telemetry`), and
the streams it asks for.

The vehicle is asked (MAV_CMD_SET_MESSAGE_INTERVAL) for GLOBAL_POSITION_INT at the telemetry rate
(position and velocity from one message) and, when a light is watched, ACTUATOR_OUTPUT_STATUS
(2 Hz, `mavlink_link.LIGHT_STATUS_HZ`);
the streams no consumer reads (`UNUSED_STREAMS`: attitude, local position, VFR_HUD, …) are
switched off, as show ground stations do to keep the radio free: about 20 messages per vehicle
per second instead of PX4's ~50. Heard: HEARTBEAT (mode, armed, link alive), SYS_STATUS
(battery, pre-arm health), EXTENDED_SYS_STATE (in air), GPS_RAW_INT, HOME_POSITION,
MISSION_CURRENT / MISSION_ITEM_REACHED (progress, MAVSDK's convention: `current == total` once
the last item is reached).
"""

from __future__ import annotations

import asyncio
import math
from collections.abc import AsyncIterator, Callable
from typing import Any

import pymap3d
from pymavlink.dialects.v20 import common as mavlink

from gcs_plugin.errors import LinkError, LinkTimeout
from gcs_plugin.links.base import (
    BatterySample,
    MissionProgress,
    PositionSample,
    VehicleStatus,
    VelocitySample,
)
from gcs_plugin.links.mavsdk_bridge import Broadcast
from gcs_plugin.links.px4_telemetry import GpsSample
from mission.model import GeoPoint

#: PX4 custom main / sub modes as PX4 and QGroundControl spell them
_MAIN_MODES = {1: "MANUAL", 2: "ALTCTL", 3: "POSCTL", 5: "ACRO", 6: "OFFBOARD",
               7: "STABILIZED", 8: "RATTITUDE"}
_AUTO_MODES = {1: "AUTO.READY", 2: "AUTO.TAKEOFF", 3: "AUTO.LOITER", 4: "AUTO.MISSION",
               5: "AUTO.RTL", 6: "AUTO.LAND", 8: "AUTO.FOLLOW_TARGET", 9: "AUTO.PRECLAND"}
_IN_AIR = (mavlink.MAV_LANDED_STATE_IN_AIR, mavlink.MAV_LANDED_STATE_TAKEOFF,
           mavlink.MAV_LANDED_STATE_LANDING)
_GPS_BIT = mavlink.MAV_SYS_STATUS_SENSOR_GPS
_PREARM_BIT = mavlink.MAV_SYS_STATUS_PREARM_CHECK

#: streams PX4 sends by default that nothing in the ground station reads: switched off
UNUSED_STREAMS = (
    mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED, mavlink.MAVLINK_MSG_ID_ATTITUDE,
    mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION, mavlink.MAVLINK_MSG_ID_VFR_HUD,
    mavlink.MAVLINK_MSG_ID_ALTITUDE, mavlink.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW,
    mavlink.MAVLINK_MSG_ID_BATTERY_STATUS, mavlink.MAVLINK_MSG_ID_SYSTEM_TIME,
)


def px4_mode_name(custom_mode: int) -> str:
    """PX4's flight mode name from HEARTBEAT.custom_mode (main mode in byte 2, sub in byte 3)."""
    main, sub = (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF
    if main == 4:
        return _AUTO_MODES.get(sub, f"AUTO.{sub}")
    return _MAIN_MODES.get(main, "UNKNOWN")


class MavlinkTelemetry:
    """`MavlinkLink`'s telemetry (a mixin): `_start_streams` makes the hubs, `_on_message`
    routes the vehicle's messages into them. Uses the link's `_clock`, `enu_origin`,
    `_light_output`, `_light_on_above_us`, `_mission_total`, `name` and `_require`."""

    def _start_streams(self, loop: asyncio.AbstractEventLoop) -> None:
        self.position_hub: Broadcast[PositionSample] = Broadcast(loop)
        self.velocity_hub: Broadcast[VelocitySample] = Broadcast(loop)
        self.battery_hub: Broadcast[BatterySample] = Broadcast(loop)
        self.status_hub: Broadcast[VehicleStatus] = Broadcast(loop)
        self.progress_hub: Broadcast[MissionProgress] = Broadcast(loop)
        self.gps_hub: Broadcast[GpsSample] = Broadcast(loop)
        self.connected_hub: Broadcast[bool] = Broadcast(loop)
        self.ready = asyncio.Event()
        self._mode, self._armed, self._in_air, self._light_on = "UNKNOWN", False, False, False
        self._fix = 0
        self._prearm_ok = False
        self._progress = (0, 0)
        self._reached = -1
        self._handlers: dict[str, Callable[[Any], None]] = {
            "HEARTBEAT": self._on_heartbeat, "GLOBAL_POSITION_INT": self._on_position,
            "SYS_STATUS": self._on_sys_status, "EXTENDED_SYS_STATE": self._on_extended,
            "GPS_RAW_INT": self._on_gps, "HOME_POSITION": self._on_home,
            "MISSION_CURRENT": self._on_mission_current,
            "MISSION_ITEM_REACHED": self._on_item_reached,
            "ACTUATOR_OUTPUT_STATUS": self._on_actuators,
        }

    def _on_telemetry(self, kind: str, msg: Any) -> bool:
        """Handle one telemetry message; False when `kind` is not telemetry."""
        handler = self._handlers.get(kind)
        if handler is None:
            return False
        handler(msg)
        return True

    # ----------------------------------------------------------------- handlers
    def _on_heartbeat(self, msg: Any) -> None:
        if msg.get_srcComponent() != mavlink.MAV_COMP_ID_AUTOPILOT1:
            return
        self.last_heartbeat_s = self._clock()
        if not self._connected:
            self._connected = True
            self.connected_hub.publish(True)
        mode = px4_mode_name(msg.custom_mode)
        armed = bool(msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
        if (mode, armed) != (self._mode, self._armed):
            self._mode, self._armed = mode, armed
            self.status_hub.publish(self._status())

    def _on_position(self, msg: Any) -> None:
        self.last_heard_s = t = self._clock()
        lat, lon, alt = msg.lat * 1e-7, msg.lon * 1e-7, msg.alt * 1e-3
        enu = None
        origin = self.enu_origin or self._home
        if origin is not None:
            e, n, u = pymap3d.geodetic2enu(lat, lon, alt, origin.lat_deg, origin.lon_deg,
                                           origin.alt_amsl_m)
            enu = (float(e), float(n), float(u))
        self.position_hub.publish(PositionSample(t, lat, lon, alt, msg.relative_alt * 1e-3, enu))
        self.velocity_hub.publish(VelocitySample(t, (msg.vy * 0.01, msg.vx * 0.01,
                                                     -msg.vz * 0.01)))
        self._check_ready()

    def _on_sys_status(self, msg: Any) -> None:
        pct = msg.battery_remaining
        frac = pct / 100.0 if 0 <= pct <= 100 else None
        volts = msg.voltage_battery / 1000.0 if msg.voltage_battery != 0xFFFF else math.nan
        self.battery_hub.publish(BatterySample(self._clock(), volts, frac))
        present = msg.onboard_control_sensors_present
        healthy = msg.onboard_control_sensors_health
        self._prearm_ok = not (present & _PREARM_BIT) or bool(healthy & _PREARM_BIT)
        self._check_ready()

    def _on_extended(self, msg: Any) -> None:
        if msg.landed_state == mavlink.MAV_LANDED_STATE_UNDEFINED:
            return
        in_air = msg.landed_state in _IN_AIR
        if in_air != self._in_air:
            self._in_air = in_air
            self.status_hub.publish(self._status())

    def _on_gps(self, msg: Any) -> None:
        self._fix = int(msg.fix_type)
        self.gps_hub.publish(GpsSample(self._clock(), self._fix, int(msg.satellites_visible)))
        self._check_ready()

    def _on_home(self, msg: Any) -> None:
        self._home = GeoPoint(msg.latitude * 1e-7, msg.longitude * 1e-7, msg.altitude * 1e-3)
        self._check_ready()

    def _on_mission_current(self, msg: Any) -> None:
        total = self._mission_total or int(getattr(msg, "total", 0) or 0)
        current = int(msg.seq)
        if total and self._reached >= total - 1:
            current = total
        self._publish_progress(current, total)

    def _on_item_reached(self, msg: Any) -> None:
        self._reached = int(msg.seq)
        total = self._mission_total
        if total and self._reached >= total - 1:
            self._publish_progress(total, total)

    def _publish_progress(self, current: int, total: int) -> None:
        if (current, total) != self._progress:
            self._progress = (current, total)
            self.progress_hub.publish(MissionProgress(self._clock(), current, total))

    def _on_actuators(self, msg: Any) -> None:
        n = self._light_output
        if n is None or n > len(msg.actuator):
            return
        on = msg.actuator[n - 1] > self._light_on_above_us
        if on != self._light_on:
            self._light_on = on
            self.status_hub.publish(self._status())

    def _check_ready(self) -> None:
        if not self.ready.is_set() and self._fix >= 3 and self._prearm_ok \
                and self._home is not None and self.position_hub.latest is not None:
            self.ready.set()

    def _status(self) -> VehicleStatus:
        return VehicleStatus(self._clock(), self._mode, self._armed, self._in_air,
                             self._light_on)

    # ----------------------------------------------------------------- the link's answers
    @property
    def is_connected(self) -> bool:
        return self._connected

    @property
    def flight_mode(self) -> str:
        return self._mode

    async def wait_ready(self, timeout_s: float = 30.0) -> None:
        """Wait for a 3-D fix, a global position, home and PX4's pre-arm checks passed."""
        self._require("wait_ready")
        try:
            await asyncio.wait_for(self.ready.wait(), timeout_s)
        except TimeoutError:
            raise LinkTimeout(self.name, f"wait_ready (fix {self._fix}, pre-arm "
                                         f"{'ok' if self._prearm_ok else 'failing'}, home "
                                         f"{'known' if self._home else 'unknown'})",
                              timeout_s) from None

    async def home(self) -> GeoPoint:
        self._require("home")
        if self._home is None:
            raise LinkError(self.name, "home", "the vehicle has not reported a home position yet")
        return self._home

    def positions(self) -> AsyncIterator[PositionSample]:
        self._require("positions")
        return self.position_hub.stream()

    def velocities(self) -> AsyncIterator[VelocitySample]:
        self._require("velocities")
        return self.velocity_hub.stream()

    def batteries(self) -> AsyncIterator[BatterySample]:
        self._require("batteries")
        return self.battery_hub.stream()

    def statuses(self) -> AsyncIterator[VehicleStatus]:
        self._require("statuses")
        if self.status_hub.latest is None:
            self.status_hub.publish(self._status())
        return self.status_hub.stream()

    def mission_progress(self) -> AsyncIterator[MissionProgress]:
        self._require("mission_progress")
        return self.progress_hub.stream()

    def gps(self) -> AsyncIterator[GpsSample]:
        self._require("gps")
        return self.gps_hub.stream()
