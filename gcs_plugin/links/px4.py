"""PX4 vehicles over MAVLink through MAVSDK 4's native binding: `PX4Link` implements `VehicleLink`.

Connection URLs are MAVSDK's current form: `udpin://0.0.0.0:14541` (listen, as with PX4 SITL),
`udpout://HOST:PORT`, `tcpout://HOST:PORT`, `serial:///dev/ttyUSB0:57600`.

One `Mavsdk` instance per vehicle, or `MavsdkHost`s shared by several links
(`PX4Link(url, host=...)`, `MavsdkPool`); `px4_links` picks: per vehicle up to
`PER_VEHICLE_LIMIT` (12) vehicles — each instance has its own io/callback threads, so one slow
vehicle never queues behind another's callbacks, and a vehicle needs no known system id —
and a pool of up to 8 shared instances beyond, because the MAVLink channel table is per process
(16 channels, one per instance; see `MavsdkPool`). `bench/bench_upload.py --mavsdk ...`
measures the three.

Every step raises a `LinkError` subclass naming the vehicle (`name`, e.g. "px4:3") and the step;
every wait has a timeout. Native `*_async` calls are bridged to asyncio (see `mavsdk_bridge`), so
no executor thread is held per call. Telemetry times `t_s` are the injected `clock` (default
`time.time`, Unix seconds) at reception.

Frames: `positions()` gives WGS84 (AMSL and relative to home) and ENU metres from `enu_origin`
(the plan origin; the vehicle's home if none is given). Offboard setpoints are ENU metres from
`enu_origin`; they are converted to PX4's local NED, whose origin is the EKF origin
(GPS_GLOBAL_ORIGIN, or home when the vehicle does not report one).
"""

from __future__ import annotations

import asyncio
import base64
import contextlib
import math
import time
from collections.abc import AsyncIterator, Callable, Sequence
from dataclasses import dataclass

import pymap3d
from mavsdk.component_type import ComponentType
from mavsdk.exceptions import MavsdkError
from mavsdk.mavsdk import Configuration, Mavsdk
from mavsdk.plugins.action import Action, ActionResult
from mavsdk.plugins.mission_raw import MissionItem as RawItem
from mavsdk.plugins.mission_raw import MissionRaw, MissionRawResult
from mavsdk.plugins.offboard import (
    AccelerationNed,
    Offboard,
    OffboardResult,
    PositionNedYaw,
    VelocityNedYaw,
)
from mavsdk.plugins.param import Param, ParamError, ParamResult
from mavsdk.plugins.rtk import RtcmData, Rtk, RtkError
from mavsdk.plugins.telemetry import FlightMode, Telemetry, TelemetryResult

from gcs_plugin.errors import CommandDenied, LinkError, LinkTimeout, MissionRejected
from gcs_plugin.links.base import (
    BatterySample,
    MissionProgress,
    PositionSample,
    VehicleStatus,
    VelocitySample,
)
from gcs_plugin.links.mavsdk_bridge import Broadcast, _post, call_native
from mission.model import GeoPoint, MissionItem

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

# a float call on an int parameter: MAVSDK says WRONG_TYPE for the sim's PARAM_VALUE and
# TYPE_MISMATCH for PX4's own answer (measured on PX4 SITL with COM_OBL_RC_ACT, an INT32)
_WRONG_TYPE = frozenset({ParamResult.WRONG_TYPE, ParamResult.TYPE_MISMATCH})

_DENIED_ACTION = {
    ActionResult.COMMAND_DENIED,
    ActionResult.COMMAND_DENIED_LANDED_STATE_UNKNOWN,
    ActionResult.COMMAND_DENIED_NOT_LANDED,
    ActionResult.UNSUPPORTED,
    ActionResult.PARAMETER_ERROR,
    ActionResult.INVALID_ARGUMENT,
}
_REJECTED_MISSION = {
    MissionRawResult.ERROR,
    MissionRawResult.TOO_MANY_MISSION_ITEMS,
    MissionRawResult.UNSUPPORTED,
    MissionRawResult.DENIED,
    MissionRawResult.INVALID_ARGUMENT,
    MissionRawResult.MISSION_TYPE_NOT_CONSISTENT,
    MissionRawResult.INVALID_SEQUENCE,
    MissionRawResult.CURRENT_INVALID,
    MissionRawResult.INT_MESSAGES_NOT_SUPPORTED,
}


@dataclass(frozen=True)
class GpsSample:
    """GPS_RAW_INT as MAVSDK's gps_info gives it: fix_type 0 none … 3 3-D, 4 DGPS, 5 RTK float,
    6 RTK fixed."""

    t_s: float
    fix_type: int
    satellites: int


# MAVSDK's rtk plugin sends one call as at most 4 GPS_RTCM_DATA fragments of 180 bytes
RTCM_CALL_MAX_BYTES = 4 * 180


@dataclass(frozen=True)
class HealthSample:
    """What PX4 reports about its readiness (MAVSDK Health)."""

    t_s: float
    local_position_ok: bool
    global_position_ok: bool
    home_position_ok: bool
    armable: bool


def _gcs_configuration() -> Configuration:
    return Configuration.create_with_component_type(ComponentType.GROUND_STATION)


class MavsdkHost:
    """One `Mavsdk` instance shared by several links; each link adds its own connection.

    Systems are told apart by system id, so every link on a shared host must know its vehicle's
    system id (`PX4Link(..., system_id=N)`).
    """

    def __init__(self) -> None:
        self._mavsdk = Mavsdk(_gcs_configuration())

    @property
    def mavsdk(self) -> Mavsdk:
        return self._mavsdk

    async def system_with_id(self, system_id: int, timeout_s: float):
        """The discovered autopilot system with this id; TimeoutError if none appears in time."""
        loop = asyncio.get_running_loop()
        changed = asyncio.Event()
        handle = self._mavsdk.subscribe_on_new_system(lambda _ud: _post(loop, changed.set))
        try:
            async with asyncio.timeout(timeout_s):
                while True:
                    for system in self._mavsdk.get_systems():
                        if system.get_system_id() == system_id and system.has_autopilot():
                            return system
                    changed.clear()
                    with contextlib.suppress(TimeoutError):
                        async with asyncio.timeout(0.5):  # has_autopilot may turn true later
                            await changed.wait()
        finally:
            self._mavsdk.unsubscribe_on_new_system(handle)

    def close(self) -> None:
        self._mavsdk.destroy()


class MavsdkPool:
    """Spreads links over at most `max_instances` shared `MavsdkHost`s (round robin).

    Why: the MAVLink C library behind MAVSDK has one channel table per process
    (MAVLINK_COMM_NUM_BUFFERS = 16) and every `Mavsdk` instance takes a channel for itself.
    Past ~16 instances MAVSDK logs "Could not get a MAVLink channel, using default 0" and
    instances share channel 0's parser state; with 50 instances we saw `free(): invalid size`
    at exit. One instance for all vehicles avoids that but funnels every callback through one
    thread ("Dropping subscription callbacks ... a subscriber is not keeping up" at 50).
    A few shared instances keep both in check.
    """

    def __init__(self, max_instances: int = 8) -> None:
        if not 1 <= max_instances <= 12:
            raise ValueError(f"max_instances must be 1..12 (MAVLink has 16 channels), "
                             f"got {max_instances}")
        self.max_instances = max_instances
        self.hosts: list[MavsdkHost] = []
        self._next = 0

    def next_host(self) -> MavsdkHost:
        i = self._next % self.max_instances
        self._next += 1
        if i == len(self.hosts):
            self.hosts.append(MavsdkHost())
        return self.hosts[i]

    def close(self) -> None:
        for h in self.hosts:
            h.close()
        self.hosts.clear()


# One Mavsdk instance per vehicle up to this many vehicles; beyond, a MavsdkPool.
PER_VEHICLE_LIMIT = 12


def px4_links(urls: Sequence[str], system_ids: Sequence[int] | None = None, *,
              mavsdk: str = "auto", pool_size: int = 8,
              **link_kw) -> tuple[list[PX4Link], MavsdkPool | None]:
    """Links for `urls`, and the pool to close after them (None when each has its own).

    `mavsdk`: "per_vehicle", "pooled" or "auto" (per vehicle up to PER_VEHICLE_LIMIT
    vehicles). Pooled links share instances and are told apart by system id, so
    `system_ids` is required then.
    """
    kind = mavsdk
    if kind == "auto":
        kind = "per_vehicle" if len(urls) <= PER_VEHICLE_LIMIT else "pooled"
    if kind == "per_vehicle":
        ids = list(system_ids) if system_ids is not None else [None] * len(urls)
        return [PX4Link(u, system_id=i, **link_kw) for u, i in zip(urls, ids, strict=True)], None
    if kind != "pooled":
        raise ValueError(f"mavsdk must be auto, per_vehicle or pooled, not {mavsdk!r}")
    if system_ids is None:
        raise ValueError("pooled MAVSDK instances need the vehicles' system ids")
    pool = MavsdkPool(pool_size)
    links = [PX4Link(u, system_id=i, host=pool.next_host(), **link_kw)
             for u, i in zip(urls, system_ids, strict=True)]
    return links, pool


class PX4Link:
    """A PX4 vehicle. See the module docstring for URLs, frames and the threading model."""

    def __init__(
        self,
        url: str,
        *,
        system_id: int | None = None,
        name: str | None = None,
        enu_origin: GeoPoint | None = None,
        host: MavsdkHost | None = None,
        telemetry_rate_hz: float = 10.0,
        light_output: int | None = None,
        light_on_above_us: float = 1500.0,
        light_set: int = 1,
        clock: Callable[[], float] = time.time,
    ) -> None:
        self.url = url
        self.system_id = system_id or 0
        self._expected_system_id = system_id
        self.name = name or (f"px4:{system_id}" if system_id else f"px4@{url}")
        self.enu_origin = enu_origin
        self._host = host
        self._own_mavsdk: Mavsdk | None = None
        self._connection = None
        self._system = None
        self._telemetry_rate_hz = telemetry_rate_hz
        self._light_output = light_output
        self._light_on_above_us = light_on_above_us
        self._light_set = light_set
        self._clock = clock
        self._subs: list[tuple[Callable, object]] = []
        self._home: GeoPoint | None = None
        self._local_origin: GeoPoint | None = None
        self._mission_total = 0
        self._light_on = False
        self._connected = False
        self.last_heard_s: float | None = None
        self._param_types: dict[str, str] = {}   # "float" | "int", learnt by reading
        self.upload_attempts = 3        # whole-transfer attempts on a MAVSDK transfer timeout
        self.transfer_retries = 0       # how many whole transfers were started again

    # ----------------------------------------------------------------- connection
    async def connect(self, timeout_s: float = 20.0) -> None:
        """Open the connection and wait for the vehicle's autopilot to appear (idempotent)."""
        if self._system is not None:
            return
        loop = asyncio.get_running_loop()
        try:
            if self._host is None:
                self._own_mavsdk = Mavsdk(_gcs_configuration())
                mavsdk = self._own_mavsdk
            else:
                if self._expected_system_id is None:
                    raise LinkError(self.name, "connect", "a shared MavsdkHost needs system_id")
                mavsdk = self._host.mavsdk
            self._connection = mavsdk.add_any_connection_with_handle(self.url)
        except (ConnectionError, MavsdkError) as exc:
            # MAVSDK raises its own ConnectionError (a MavsdkError, not the builtin), e.g.
            # BIND_ERROR when the UDP port is taken
            raise LinkError(self.name, "connect", f"{self.url}: {exc}") from exc
        try:
            if self._host is None:
                system = await self._first_autopilot(mavsdk, timeout_s)
            else:
                system = await self._host.system_with_id(self._expected_system_id, timeout_s)
        except TimeoutError:
            raise LinkTimeout(self.name, "connect", timeout_s) from None
        sysid = system.get_system_id()
        if self._expected_system_id is not None and sysid != self._expected_system_id:
            raise LinkError(self.name, "connect",
                            f"expected system id {self._expected_system_id} on {self.url}, "
                            f"found {sysid}")
        self._system = system
        self.system_id = sysid
        if self.name.startswith("px4@"):
            self.name = f"px4:{sysid}"
        self._act = Action(system)
        self._mission = MissionRaw(system)
        self._telemetry = Telemetry(system)
        self._offboard = Offboard(system)
        self._param = Param(system)
        self._rtk = Rtk(system)
        self._start_streams(loop)
        await self._set_rates()

    async def _first_autopilot(self, mavsdk: Mavsdk, timeout_s: float):
        loop = asyncio.get_running_loop()
        fut: asyncio.Future = loop.create_future()

        def on_result(system) -> None:
            _post(loop, lambda: fut.done() or fut.set_result(system))

        handle = mavsdk.first_autopilot_async(timeout_s, on_result)
        try:
            system = await asyncio.wait_for(fut, timeout_s + 1.0)
        finally:
            mavsdk.cancel_first_autopilot(handle)
        if system is None:
            raise TimeoutError
        return system

    def _start_streams(self, loop: asyncio.AbstractEventLoop) -> None:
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
        tel = self._telemetry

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

        self._subs = [
            (tel.unsubscribe_position, tel.subscribe_position(on_position)),
            (tel.unsubscribe_velocity_ned, tel.subscribe_velocity_ned(on_velocity)),
            (tel.unsubscribe_battery, tel.subscribe_battery(on_battery)),
            (tel.unsubscribe_flight_mode, tel.subscribe_flight_mode(on_mode)),
            (tel.unsubscribe_armed, tel.subscribe_armed(on_armed)),
            (tel.unsubscribe_in_air, tel.subscribe_in_air(on_in_air)),
            (tel.unsubscribe_home, tel.subscribe_home(on_home)),
            (tel.unsubscribe_health, tel.subscribe_health(on_health)),
            (tel.unsubscribe_gps_info, tel.subscribe_gps_info(on_gps)),
            (self._mission.unsubscribe_mission_progress,
             self._mission.subscribe_mission_progress(on_progress)),
            (self._system.unsubscribe_is_connected,
             self._system.subscribe_is_connected(on_connected)),
        ]
        if self._light_output is not None:
            self._subs.append((tel.unsubscribe_actuator_output_status,
                               tel.subscribe_actuator_output_status(on_actuators)))
        self._connected = True
        self.connected_hub.publish(True)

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

    async def close(self) -> None:
        subs, self._subs = self._subs, []
        for unsubscribe, handle in subs:
            unsubscribe(handle)
        if self._own_mavsdk is not None:
            mavsdk, self._own_mavsdk = self._own_mavsdk, None
            await asyncio.to_thread(mavsdk.destroy)
        elif self._host is not None and self._connection is not None:
            self._host.mavsdk.remove_connection(self._connection)
        self._connection = None
        self._system = None

    def _require(self, step: str) -> None:
        if self._system is None:
            raise LinkError(self.name, step, "not connected (call connect() first)")

    # ----------------------------------------------------------------- telemetry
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

    @property
    def mavsdk_instance(self) -> object:
        """The Mavsdk instance this link sends through: GPS_RTCM_DATA has no target system, so
        MAVSDK sends it on every connection of the instance (gcs_plugin.rtk.forwarder sends
        once per instance)."""
        return self._own_mavsdk if self._own_mavsdk is not None else self._host

    def send_rtcm(self, frame: bytes) -> int:
        """Send RTCM3 bytes as GPS_RTCM_DATA through MAVSDK's rtk plugin (which fragments
        each call into <= 4 x 180 bytes with the fragment id and one sequence id per call, as
        the MAVLink definition says); longer data goes in 720-byte calls. Non-blocking (MAVSDK
        queues the messages). Returns the number of calls; LinkError when MAVSDK refuses."""
        self._require("send_rtcm")
        calls = 0
        for i in range(0, len(frame), RTCM_CALL_MAX_BYTES):
            chunk = frame[i:i + RTCM_CALL_MAX_BYTES]
            try:
                self._rtk.send_rtcm_data(RtcmData(base64.b64encode(chunk).decode("ascii")))
            except RtkError as exc:
                raise LinkError(self.name, "send_rtcm", str(exc)) from exc
            calls += 1
        return calls

    # ----------------------------------------------------------------- missions
    async def upload_mission(self, items: Sequence[MissionItem], timeout_s: float = 60.0) -> None:
        """Upload through mission_raw, then download and compare item by item."""
        await self._upload("upload_mission", items, 0, timeout_s)

    async def upload_geofence(self, items: Sequence[MissionItem], timeout_s: float = 30.0) -> None:
        await self._upload("upload_geofence", items, 1, timeout_s)

    async def _upload(self, step: str, items: Sequence[MissionItem], mission_type: int,
                      timeout_s: float) -> None:
        """Upload, download, compare. A transfer that MAVSDK gives up on (its per-message
        retries exhausted, e.g. on a lossy radio) is started again from scratch, up to
        `upload_attempts` times within `timeout_s`; a refusal by the vehicle is final."""
        self._require(step)
        if not items:
            raise MissionRejected(self.name, step, "no items to upload")
        raw = [_to_raw(it, mission_type) for it in items]
        mr = self._mission
        upload = mr.upload_mission_async if mission_type == 0 else mr.upload_geofence_async
        download = mr.download_mission_async if mission_type == 0 else mr.download_geofence_async
        loop = asyncio.get_running_loop()
        deadline = loop.time() + timeout_s
        retryable = (MissionRawResult.TIMEOUT, MissionRawResult.PROTOCOL_ERROR,
                     MissionRawResult.BUSY)
        for attempt in range(1, self.upload_attempts + 1):
            last = attempt == self.upload_attempts
            remaining = deadline - loop.time()
            if remaining <= 0:
                raise LinkTimeout(self.name, step, timeout_s)
            try:
                (result,) = await call_native(lambda cb: upload(raw, cb), remaining)
            except TimeoutError:
                with contextlib.suppress(Exception):
                    mr.cancel_mission_upload()
                raise LinkTimeout(self.name, step, timeout_s) from None
            if result in retryable and not last:
                self.transfer_retries += 1
                continue
            self._check_mission_result(step, result, len(raw))
            remaining = max(1.0, deadline - loop.time())
            try:
                result, got = await call_native(download, remaining)
            except TimeoutError:
                with contextlib.suppress(Exception):
                    mr.cancel_mission_download()
                raise LinkTimeout(self.name, f"{step} (verify download)", timeout_s) from None
            if result in retryable and not last:
                self.transfer_retries += 1
                continue
            self._check_mission_result(f"{step} (verify download)", result, len(raw))
            mismatch = _first_mismatch(raw, got)
            if mismatch is not None:
                raise MissionRejected(self.name, f"{step} (verify)", mismatch)
            break
        if mission_type == 0:
            self._mission_total = len(raw)

    def _check_mission_result(self, step: str, result: MissionRawResult, n: int) -> None:
        if result == MissionRawResult.SUCCESS:
            return
        if result == MissionRawResult.TIMEOUT:
            raise LinkError(self.name, step, f"MAVLink mission transfer of {n} items timed out")
        if result in _REJECTED_MISSION:
            raise MissionRejected(self.name, step, f"vehicle refused {n} items ({result.name})")
        raise LinkError(self.name, step, f"{result.name} ({n} items)")

    async def download_mission(self, timeout_s: float = 60.0) -> list[MissionItem]:
        self._require("download_mission")
        try:
            result, got = await call_native(self._mission.download_mission_async, timeout_s)
        except TimeoutError:
            raise LinkTimeout(self.name, "download_mission", timeout_s) from None
        self._check_mission_result("download_mission", result, 0)
        return [_from_raw(r) for r in got]

    # ----------------------------------------------------------------- commands
    async def _action(self, step: str, start: Callable, timeout_s: float) -> None:
        self._require(step)
        try:
            (result,) = await call_native(start, timeout_s)
        except TimeoutError:
            raise LinkTimeout(self.name, step, timeout_s) from None
        if result == ActionResult.SUCCESS:
            return
        if result == ActionResult.TIMEOUT:
            raise LinkError(self.name, step, "no COMMAND_ACK (MAVSDK retries exhausted)")
        if result in _DENIED_ACTION:
            raise CommandDenied(self.name, step, result.name)
        raise LinkError(self.name, step, result.name)

    async def arm(self, timeout_s: float = 10.0) -> None:
        await self._action("arm", lambda cb: self._act.arm_async(cb), timeout_s)

    async def disarm(self, timeout_s: float = 10.0) -> None:
        await self._action("disarm", lambda cb: self._act.disarm_async(cb), timeout_s)

    async def takeoff(self, alt_rel_home_m: float, timeout_s: float = 30.0) -> None:
        """Take off to `alt_rel_home_m` (sets MIS_TAKEOFF_ALT through the param protocol, then
        MAV_CMD_NAV_TAKEOFF; MAVSDK's set_takeoff_altitude did not get its PARAM_VALUE
        accepted by the simulated vehicles, the plain parameter path works on both)."""
        await self.set_param("MIS_TAKEOFF_ALT", float(alt_rel_home_m), timeout_s)
        await self._action("takeoff", lambda cb: self._act.takeoff_async(cb), timeout_s)

    async def start_mission(self, at_unix_s: float | None = None, timeout_s: float = 10.0) -> None:
        """Start the uploaded mission; with `at_unix_s`, send the command at that wall-clock time.

        The wait runs on this machine's clock (`clock`), so all links of one ground station fire
        within the event loop's scheduling jitter of each other.
        """
        if at_unix_s is not None:
            delay = at_unix_s - self._clock()
            if delay > 0:
                await asyncio.sleep(delay)
        self._require("start_mission")
        try:
            (result,) = await call_native(self._mission.start_mission_async, timeout_s)
        except TimeoutError:
            raise LinkTimeout(self.name, "start_mission", timeout_s) from None
        if result != MissionRawResult.SUCCESS:
            if result in _REJECTED_MISSION:
                raise CommandDenied(self.name, "start_mission", result.name)
            raise LinkError(self.name, "start_mission", result.name)

    async def hold(self, timeout_s: float = 10.0) -> None:
        await self._action("hold", lambda cb: self._act.hold_async(cb), timeout_s)

    async def set_light(self, on: bool, color_rgb: tuple[int, int, int] | None = None,
                        rgb_sets: tuple[int, int, int] | None = None,
                        timeout_s: float = 5.0) -> None:
        """Light on/off: MAV_CMD_DO_SET_ACTUATOR (187) as COMMAND_LONG, actuator set
        `light_set` = +1 / −1 (PX4 drives the output whose PWM_MAIN_FUNCn is 300 + set); with
        `rgb_sets`, each colour channel 0..255 → −1..+1. The ACK says PX4 took the command; the
        light itself is confirmed by the reported output (`statuses()` light_on, from
        ACTUATOR_OUTPUT_STATUS of `light_output`)."""
        values = [(self._light_set, 1.0 if on else -1.0)]
        for s, c in zip(rgb_sets or (), color_rgb or (0, 0, 0), strict=False):
            values.append((s, -1.0 + 2.0 * c / 255.0 if on else -1.0))
        for index, value in values:
            await self._action("light", lambda cb, i=index, v=value:
                               self._act.set_actuator_async(i, float(v), cb), timeout_s)

    async def resume(self, timeout_s: float = 10.0) -> None:
        """Continue the mission from the current item (MISSION_START from current)."""
        await self.start_mission(None, timeout_s)

    async def land(self, timeout_s: float = 10.0) -> None:
        await self._action("land", lambda cb: self._act.land_async(cb), timeout_s)

    async def return_to_launch(self, timeout_s: float = 10.0) -> None:
        await self._action("return_to_launch",
                           lambda cb: self._act.return_to_launch_async(cb), timeout_s)

    async def goto(self, target: GeoPoint, yaw_deg: float = 0.0, timeout_s: float = 10.0) -> None:
        await self._action(
            "goto",
            lambda cb: self._act.goto_location_async(target.lat_deg, target.lon_deg,
                                                        target.alt_amsl_m, yaw_deg, cb),
            timeout_s)

    # ----------------------------------------------------------------- parameters
    async def get_param(self, name: str, timeout_s: float = 10.0) -> float:
        """A PX4 parameter's value (float or int parameters; ints come back as float)."""
        self._require("get_param")
        return await self._param_call("get_param", name, None, timeout_s)

    async def set_param(self, name: str, value: float, timeout_s: float = 10.0) -> None:
        self._require("set_param")
        await self._param_call("set_param", name, value, timeout_s)

    async def _param_call(self, step: str, name: str, value: float | None, timeout_s: float):
        """MAVSDK's param plugin has no async variant: run it in a thread, with a timeout.

        A parameter's type (float or int) is learnt by reading it (a read of the wrong type is
        refused by MAVSDK locally) and kept, and a value is always set with that type: a set
        of the wrong type reaches PX4, which answers PARAM_ERROR ("param types mismatch"), and
        MAVSDK's parameter queue then mis-attributed the next answers (seen on PX4 SITL: the
        MIS_TAKEOFF_ALT set after it was lost, PX4 took off to its 2.5 m default)."""
        p, types = self._param, self._param_types

        def read() -> float:
            if types.get(name) != "int":
                try:
                    v = float(p.get_param_float(name))
                    types[name] = "float"
                    return v
                except ParamError as exc:
                    if exc.result not in _WRONG_TYPE:
                        raise
            v = float(p.get_param_int(name))
            types[name] = "int"
            return v

        def work():
            if value is None or name not in types:
                got = read()
                if value is None:
                    return got
            if types[name] == "int":
                p.set_param_int(name, round(value))
            else:
                p.set_param_float(name, float(value))
            return None

        try:
            return await asyncio.wait_for(asyncio.to_thread(work), timeout_s)
        except TimeoutError:
            raise LinkTimeout(self.name, f"{step} {name}", timeout_s) from None
        except ParamError as exc:
            if exc.result == ParamResult.TIMEOUT:
                raise LinkTimeout(self.name, f"{step} {name}", timeout_s) from exc
            raise LinkError(self.name, f"{step} {name}", exc.result.name) from exc

    # ----------------------------------------------------------------- offboard
    async def local_origin(self, timeout_s: float = 3.0) -> GeoPoint:
        """PX4's local NED origin: GPS_GLOBAL_ORIGIN if reported, else home."""
        if self._local_origin is None:
            self._require("local_origin")
            try:
                result, o = await call_native(self._telemetry.get_gps_global_origin_async,
                                              timeout_s)
                if result == TelemetryResult.SUCCESS and math.isfinite(o.latitude_deg):
                    self._local_origin = GeoPoint(o.latitude_deg, o.longitude_deg, o.altitude_m)
            except TimeoutError:
                pass
            if self._local_origin is None:
                self._local_origin = await self.home()
        return self._local_origin

    async def set_position_setpoint(
        self,
        pos_enu_m: tuple[float, float, float],
        vel_enu_m_s: tuple[float, float, float] | None = None,
        acc_enu_m_s2: tuple[float, float, float] | None = None,
        yaw_deg: float = 0.0,
    ) -> None:
        """Send one offboard setpoint (ENU metres from `enu_origin`); MAVSDK repeats it."""
        self._require("set_position_setpoint")
        n, e, d = await self._enu_to_local_ned(pos_enu_m)
        pos = PositionNedYaw(n, e, d, yaw_deg)
        try:
            if vel_enu_m_s is None:
                self._offboard.set_position_ned(pos)
                return
            vel = VelocityNedYaw(vel_enu_m_s[1], vel_enu_m_s[0], -vel_enu_m_s[2], yaw_deg)
            if acc_enu_m_s2 is None:
                self._offboard.set_position_velocity_ned(pos, vel)
            else:
                acc = AccelerationNed(acc_enu_m_s2[1], acc_enu_m_s2[0], -acc_enu_m_s2[2])
                self._offboard.set_position_velocity_acceleration_ned(pos, vel, acc)
        except Exception as exc:  # OffboardError: the binding's own error type
            raise LinkError(self.name, "set_position_setpoint", str(exc)) from exc

    async def _enu_to_local_ned(self, pos_enu_m) -> tuple[float, float, float]:
        origin = self.enu_origin or await self.home()
        local = await self.local_origin()
        lat, lon, alt = pymap3d.enu2geodetic(pos_enu_m[0], pos_enu_m[1], pos_enu_m[2],
                                             origin.lat_deg, origin.lon_deg, origin.alt_amsl_m)
        n, e, d = pymap3d.geodetic2ned(lat, lon, alt,
                                       local.lat_deg, local.lon_deg, local.alt_amsl_m)
        return float(n), float(e), float(d)

    async def start_offboard(self, timeout_s: float = 10.0) -> None:
        """Switch to OFFBOARD; PX4 needs setpoints streaming before (send one first)."""
        self._require("start_offboard")
        try:
            (result,) = await call_native(self._offboard.start_async, timeout_s)
        except TimeoutError:
            raise LinkTimeout(self.name, "start_offboard", timeout_s) from None
        if result == OffboardResult.SUCCESS:
            return
        if result in (OffboardResult.COMMAND_DENIED, OffboardResult.NO_SETPOINT_SET):
            raise CommandDenied(self.name, "start_offboard", result.name)
        raise LinkError(self.name, "start_offboard", result.name)

    async def stop_offboard(self, timeout_s: float = 10.0) -> None:
        self._require("stop_offboard")
        try:
            (result,) = await call_native(self._offboard.stop_async, timeout_s)
        except TimeoutError:
            raise LinkTimeout(self.name, "stop_offboard", timeout_s) from None
        if result != OffboardResult.SUCCESS:
            raise LinkError(self.name, "stop_offboard", result.name)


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


def _to_raw(it: MissionItem, mission_type: int) -> RawItem:
    return RawItem(seq=it.seq, frame=it.frame, command=it.command, current=int(it.current),
                   autocontinue=int(it.autocontinue), param1=it.param1, param2=it.param2,
                   param3=it.param3, param4=it.param4, x=int(it.x), y=int(it.y), z=float(it.z),
                   mission_type=mission_type)


def _from_raw(r: RawItem) -> MissionItem:
    return MissionItem(seq=r.seq, frame=r.frame, command=r.command, param1=r.param1,
                       param2=r.param2, param3=r.param3, param4=r.param4, x=r.x, y=r.y, z=r.z,
                       autocontinue=bool(r.autocontinue), current=bool(r.current),
                       mission_type=r.mission_type)


def _close_f32(a: float, b: float) -> bool:
    """Equal as MAVLink float32 fields (NaN equals NaN: PX4 uses NaN for 'unchanged')."""
    if math.isnan(a) or math.isnan(b):
        return math.isnan(a) and math.isnan(b)
    return abs(a - b) <= 1e-6 * max(1.0, abs(a), abs(b))


def _first_mismatch(sent: list[RawItem], got: list[RawItem]) -> str | None:
    """Describe the first difference between sent and downloaded items, or None."""
    if len(sent) != len(got):
        return f"sent {len(sent)} items, downloaded {len(got)}"
    for a, b in zip(sent, got, strict=True):
        for f in ("seq", "frame", "command", "x", "y", "autocontinue"):
            if int(getattr(a, f)) != int(getattr(b, f)):
                return f"item {a.seq}: {f} sent {getattr(a, f)}, downloaded {getattr(b, f)}"
        for f in ("param1", "param2", "param3", "param4", "z"):
            if not _close_f32(float(getattr(a, f)), float(getattr(b, f))):
                return f"item {a.seq}: {f} sent {getattr(a, f)}, downloaded {getattr(b, f)}"
    return None
