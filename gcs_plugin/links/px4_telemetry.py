"""PX4 telemetry through MAVSDK: the mode names, the GPS and health samples, and the part of
`PX4Link` (`PX4Telemetry`, a mixin) that turns MAVSDK's telemetry callbacks into the link's
streams — one `Broadcast` hub per kind (`position_hub`, `status_hub`, `gps_hub`, …), fed from
MAVSDK's threads through the event loop — and answers from them (`positions()`, `home()`,
`wait_ready()`, …).

Frames: `positions()` gives WGS84 (AMSL and relative to home) and ENU metres from `enu_origin`
(the plan origin; the vehicle's home if none is given). Telemetry times `t_s` are the injected
`clock` at reception.
"""

from __future__ import annotations

import asyncio
import contextlib
import math
from collections.abc import AsyncIterator, Callable
from dataclasses import dataclass

import pymap3d
from mavsdk.plugins.telemetry import FlightMode

from gcs_plugin.errors import LinkError, LinkTimeout
from gcs_plugin.links.base import (
    BatterySample,
    MissionProgress,
    PositionSample,
    VehicleStatus,
    VelocitySample,
)
from gcs_plugin.links.mavsdk_bridge import Broadcast, _post, call_native
from mission.model import GeoPoint

# PX4 flight-mode names as PX4/QGC spell them, from MAVSDK's FlightMode.
MODE_NAMES: dict[FlightMode, str] = {
    FlightMode.UNKNOWN: "UNKNOWN",
    FlightMode.READY: "AUTO.READY",
    FlightMode.TAKEOFF: "AUTO.TAKEOFF",
    FlightMode.HOLD: "AUTO.LOITER",
    FlightMode.MISSION: "AUTO.MISSION",
    FlightMode.RETURN_TO_LAUNCH: "AUTO.RTL",
    FlightMode.LAND: "AUTO.LAND",
    FlightMode.OFFBOARD: "OFFBOARD",
    FlightMode.FOLLOW_ME: "AUTO.FOLLOW_TARGET",
    FlightMode.MANUAL: "MANUAL",
    FlightMode.ALTCTL: "ALTCTL",
    FlightMode.POSCTL: "POSCTL",
    FlightMode.ACRO: "ACRO",
    FlightMode.STABILIZED: "STABILIZED",
    FlightMode.RATTITUDE: "RATTITUDE",
}


@dataclass(frozen=True)
class GpsSample:
    """GPS_RAW_INT as MAVSDK's gps_info gives it: fix_type 0 none … 3 3-D, 4 DGPS, 5 RTK float,
    6 RTK fixed."""

    t_s: float
    fix_type: int
    satellites: int


@dataclass(frozen=True)
class HealthSample:
    """What PX4 reports about its readiness (MAVSDK Health)."""

    t_s: float
    local_position_ok: bool
    global_position_ok: bool
    home_position_ok: bool
    armable: bool


# --------------------------------------------------------------------- item conversion
def battery_remaining_frac(remaining_percent: float) -> float | None:
    """MAVSDK's `Battery.remaining_percent` as a fraction 0..1, or None when the vehicle gives
    no charge. MAVSDK 4 passes MAVLink's battery_remaining through unchanged, so a vehicle that
    does not estimate its charge (SYS_STATUS / BATTERY_STATUS battery_remaining = -1) arrives as
    -1.0, not NaN (measured against sim_harness's `battery_unknown` fault); NaN (no report yet)
    and anything outside 0..100 are no charge either."""
    if not math.isfinite(remaining_percent) or not 0.0 <= remaining_percent <= 100.0:
        return None
    return remaining_percent / 100.0


class PX4Telemetry:
    """`PX4Link`'s telemetry (a mixin): the hubs are made and subscribed at connect
    (`_start_streams`), then read by the streams and waits below. Uses the link's `_telemetry`,
    `_mission` and `_system` (MAVSDK plugins and system), `_clock`, `_require`, `enu_origin`
    and its light settings (`_light_output`, `_light_on_above_us`)."""

    def _start_streams(self, loop: asyncio.AbstractEventLoop) -> None:
        """One hub per telemetry kind, fed by MAVSDK's subscriptions (their callbacks run on
        MAVSDK's threads and post to `loop`)."""
        self.position_hub: Broadcast[PositionSample] = Broadcast(loop)
        self.velocity_hub: Broadcast[VelocitySample] = Broadcast(loop)
        self.battery_hub: Broadcast[BatterySample] = Broadcast(loop)
        self.status_hub: Broadcast[VehicleStatus] = Broadcast(loop)
        self.progress_hub: Broadcast[MissionProgress] = Broadcast(loop)
        self.health_hub: Broadcast[HealthSample] = Broadcast(loop)
        self.connected_hub: Broadcast[bool] = Broadcast(loop)
        self.gps_hub: Broadcast[GpsSample] = Broadcast(loop)
        self._mode = FlightMode.UNKNOWN
        self._armed = False
        self._in_air = False
        self._subs = self._subscribe(self._callbacks(loop))
        self._connected = True
        self.connected_hub.publish(True)

    def _callbacks(self, loop: asyncio.AbstractEventLoop) -> dict[str, Callable]:
        """MAVSDK's callbacks by telemetry kind: each posts its sample (stamped by `clock`) to
        the loop."""

        def heard() -> None:
            self.last_heard_s = self._clock()

        def on_position(p, _ud) -> None:
            _post(loop, self._on_position, p)

        def on_velocity(v, _ud) -> None:
            _post(loop, self.velocity_hub.publish,
                  VelocitySample(self._clock(), (v.east_m_s, v.north_m_s, -v.down_m_s)))

        def on_battery(b, _ud) -> None:
            frac = battery_remaining_frac(b.remaining_percent)
            _post(loop, self.battery_hub.publish, BatterySample(self._clock(), b.voltage_v, frac))

        def on_mode(m, _ud) -> None:
            _post(loop, self._on_state, "mode", m)

        def on_armed(a, _ud) -> None:
            _post(loop, self._on_state, "armed", bool(a))

        def on_in_air(a, _ud) -> None:
            _post(loop, self._on_state, "in_air", bool(a))

        def on_home(h, _ud) -> None:
            if math.isfinite(h.latitude_deg):
                _post(loop, self._on_home, h)

        def on_health(h, _ud) -> None:
            _post(loop, self.health_hub.publish, HealthSample(
                self._clock(), bool(h.is_local_position_ok), bool(h.is_global_position_ok),
                bool(h.is_home_position_ok), bool(h.is_armable)))
            _post(loop, heard)

        def on_progress(p, _ud) -> None:
            _post(loop, self.progress_hub.publish,
                  MissionProgress(self._clock(), int(p.current), int(p.total)))

        def on_actuators(a, _ud) -> None:
            if self._light_output is not None and len(a.actuator) >= self._light_output:
                on = a.actuator[self._light_output - 1] > self._light_on_above_us
                _post(loop, self._on_state, "light", on)

        def on_connected(c, _ud) -> None:
            _post(loop, self._on_connected, bool(c))

        def on_gps(g, _ud) -> None:
            _post(loop, self.gps_hub.publish,
                  GpsSample(self._clock(), int(g.fix_type), int(g.num_satellites)))

        return {"position": on_position, "velocity": on_velocity, "battery": on_battery,
                "mode": on_mode, "armed": on_armed, "in_air": on_in_air, "home": on_home,
                "health": on_health, "progress": on_progress, "actuators": on_actuators,
                "connected": on_connected, "gps": on_gps}

    def _subscribe(self, cb: dict[str, Callable]) -> list[tuple[Callable, object]]:
        """Subscribe every callback; (unsubscribe, handle) pairs for `close`."""
        tel, mr = self._telemetry, self._mission
        subs = [
            (tel.unsubscribe_position, tel.subscribe_position(cb["position"])),
            (tel.unsubscribe_velocity_ned, tel.subscribe_velocity_ned(cb["velocity"])),
            (tel.unsubscribe_battery, tel.subscribe_battery(cb["battery"])),
            (tel.unsubscribe_flight_mode, tel.subscribe_flight_mode(cb["mode"])),
            (tel.unsubscribe_armed, tel.subscribe_armed(cb["armed"])),
            (tel.unsubscribe_in_air, tel.subscribe_in_air(cb["in_air"])),
            (tel.unsubscribe_home, tel.subscribe_home(cb["home"])),
            (tel.unsubscribe_health, tel.subscribe_health(cb["health"])),
            (tel.unsubscribe_gps_info, tel.subscribe_gps_info(cb["gps"])),
            (mr.unsubscribe_mission_progress, mr.subscribe_mission_progress(cb["progress"])),
            (self._system.unsubscribe_is_connected,
             self._system.subscribe_is_connected(cb["connected"])),
        ]
        if self._light_output is not None:
            subs.append((tel.unsubscribe_actuator_output_status,
                         tel.subscribe_actuator_output_status(cb["actuators"])))
        return subs

    async def _set_rates(self) -> None:
        """Ask for position/velocity (and the outputs, when the light is watched) at the
        configured rate; a refusal leaves the default."""
        tel, hz = self._telemetry, self._telemetry_rate_hz
        setters = [tel.set_rate_position_async, tel.set_rate_velocity_ned_async]
        if self._light_output is not None:
            # PX4 does not stream ACTUATOR_OUTPUT_STATUS unless asked: the light's confirmation
            setters.append(tel.set_rate_actuator_output_status_async)
        for setter in setters:
            with contextlib.suppress(TimeoutError):
                await call_native(lambda cb, s=setter: s(hz, cb), 3.0)

    def _on_position(self, p) -> None:
        self.last_heard_s = t = self._clock()
        enu = None
        origin = self.enu_origin or self._home
        if origin is not None and math.isfinite(p.latitude_deg):
            e, n, u = pymap3d.geodetic2enu(p.latitude_deg, p.longitude_deg, p.absolute_altitude_m,
                                           origin.lat_deg, origin.lon_deg, origin.alt_amsl_m)
            enu = (float(e), float(n), float(u))
        self.position_hub.publish(PositionSample(
            t, p.latitude_deg, p.longitude_deg, p.absolute_altitude_m, p.relative_altitude_m, enu))

    def _on_state(self, what: str, value) -> None:
        if what == "mode":
            self._mode = value
        elif what == "armed":
            self._armed = value
        elif what == "in_air":
            self._in_air = value
        elif what == "light":
            if value == self._light_on:
                return
            self._light_on = value
        self.status_hub.publish(self._status())

    def _status(self) -> VehicleStatus:
        return VehicleStatus(self._clock(), MODE_NAMES.get(self._mode, str(self._mode)),
                             self._armed, self._in_air, self._light_on)

    def _on_home(self, h) -> None:
        self._home = GeoPoint(h.latitude_deg, h.longitude_deg, h.absolute_altitude_m)

    def _on_connected(self, connected: bool) -> None:
        self._connected = connected
        self.connected_hub.publish(connected)

    @property
    def is_connected(self) -> bool:
        return self._connected

    @property
    def flight_mode(self) -> str:
        return MODE_NAMES.get(self._mode, str(self._mode))

    async def wait_ready(self, timeout_s: float = 30.0) -> None:
        """Wait for a global position, home and an armable vehicle (PX4's pre-flight checks)."""
        self._require("wait_ready")
        try:
            await self.health_hub.wait_for(
                lambda h: h.global_position_ok and h.home_position_ok and h.armable, timeout_s)
            async with asyncio.timeout(timeout_s):
                while self._home is None or self.position_hub.latest is None:
                    await asyncio.sleep(0.05)
        except TimeoutError:
            h = self.health_hub.latest
            raise LinkTimeout(self.name, f"wait_ready (last health: {h})", timeout_s) from None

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
        """GPS fix reports (GPS_RAW_INT.fix_type, satellites), as they arrive."""
        self._require("gps")
        return self.gps_hub.stream()
