"""PX4 vehicles over MAVLink through MAVSDK 4's native binding: `PX4Link` implements `VehicleLink`.

Connection URLs are MAVSDK's current form: `udpin://0.0.0.0:14541` (listen, as with PX4 SITL),
`udpout://HOST:PORT`, `tcpout://HOST:PORT`, `serial:///dev/ttyUSB0:57600`.

One `Mavsdk` instance per vehicle, or `MavsdkHost`s shared by several links
(`PX4Link(url, host=...)`, `MavsdkPool`, in `px4_hosts`); `px4_links` makes every command's PX4
links and picks (`link_kind`): per vehicle up to `PER_VEHICLE_LIMIT` (12) vehicles — each
instance has its own io/callback threads, so one slow vehicle never queues behind another's
callbacks, and a vehicle needs no known system id — and pymavlink's `MavlinkLink`
(`links.mavlink_link`) beyond: one MAVSDK process, pooled or not, stopped keeping up at 80-100
vehicles (README "MAVSDK instances"). The pool stays selectable (`--mavsdk pooled`).
`bench/bench_upload.py --mavsdk ...` measures them.

Every step raises a `LinkError` subclass naming the vehicle (`name`, e.g. "px4:3") and the step;
every wait has a timeout. Native `*_async` calls are bridged to asyncio (see `mavsdk_bridge`), so
no executor thread is held per call. Telemetry times `t_s` are the injected `clock` (default
`time.time`, Unix seconds) at reception.

This module: the connection, commands, offboard setpoints and RTCM. The link's other parts are
mixins, one module each: telemetry streams (`px4_telemetry`), parameters (`px4_params`), mission
transfers (`px4_missions`).

Frames: `positions()` gives WGS84 (AMSL and relative to home) and ENU metres from `enu_origin`
(the plan origin; the vehicle's home if none is given). Offboard setpoints are ENU metres from
`enu_origin`; they are converted to PX4's local NED, whose origin is the EKF origin
(GPS_GLOBAL_ORIGIN, or home when the vehicle does not report one).
"""

from __future__ import annotations

import asyncio
import base64
import math
import time
from collections.abc import Callable, Sequence

import pymap3d
from mavsdk.exceptions import MavsdkError
from mavsdk.mavsdk import Mavsdk
from mavsdk.plugins.action import Action, ActionResult
from mavsdk.plugins.mission_raw import MissionRaw, MissionRawResult
from mavsdk.plugins.offboard import (
    AccelerationNed,
    Offboard,
    OffboardResult,
    PositionNedYaw,
    VelocityNedYaw,
)
from mavsdk.plugins.param import Param
from mavsdk.plugins.rtk import RtcmData, Rtk, RtkError
from mavsdk.plugins.telemetry import Telemetry, TelemetryResult

from gcs_plugin.errors import CommandDenied, LinkError, LinkTimeout
from gcs_plugin.links.mavlink_link import link_name
from gcs_plugin.links.mavsdk_bridge import _post, call_native
from gcs_plugin.links.px4_hosts import MavsdkHost, MavsdkPool, gcs_configuration
from gcs_plugin.links.px4_missions import REJECTED_MISSION, PX4MissionTransfer
from gcs_plugin.links.px4_params import PX4Parameters
from gcs_plugin.links.px4_telemetry import PX4Telemetry
from mission.model import GeoPoint

_DENIED_ACTION = {
    ActionResult.COMMAND_DENIED,
    ActionResult.COMMAND_DENIED_LANDED_STATE_UNKNOWN,
    ActionResult.COMMAND_DENIED_NOT_LANDED,
    ActionResult.UNSUPPORTED,
    ActionResult.PARAMETER_ERROR,
    ActionResult.INVALID_ARGUMENT,
}


# MAVSDK's rtk plugin sends one call as at most 4 GPS_RTCM_DATA fragments of 180 bytes
RTCM_CALL_MAX_BYTES = 4 * 180


# One Mavsdk instance per vehicle up to this many vehicles; beyond, pymavlink links (`auto`).
PER_VEHICLE_LIMIT = 12
LINK_KINDS = ("auto", "per_vehicle", "pooled", "pymavlink")


def link_kind(mavsdk: str, n_vehicles: int) -> str:
    """The links `px4_links` makes for `n_vehicles` (all networks of one process together):
    "auto" is MAVSDK per vehicle up to PER_VEHICLE_LIMIT, pymavlink beyond (README "MAVSDK
    instances": one MAVSDK process stops keeping up past a few dozen vehicles)."""
    if mavsdk not in LINK_KINDS:
        raise ValueError(f"mavsdk must be one of {', '.join(LINK_KINDS)}, not {mavsdk!r}")
    if mavsdk == "auto":
        return "per_vehicle" if n_vehicles <= PER_VEHICLE_LIMIT else "pymavlink"
    return mavsdk


def px4_links(urls: Sequence[str], system_ids: Sequence[int] | None = None, *,
              mavsdk: str = "auto", pool_size: int = 8, network: int = 0,
              **link_kw) -> tuple[list, object | None]:
    """Links for `urls` on MAVLink network `network`, and what to close after them (a
    `MavsdkPool` or a `MavlinkNetwork`; None when each link owns its own). Every command that
    flies PX4 vehicles (`fly`, `run`, `replay`, the demo) makes its links here.

    `mavsdk`: `link_kind`'s choices. "per_vehicle": one Mavsdk instance per link; "pooled": up
    to `pool_size` shared instances, links told apart by system id (`system_ids` required);
    "pymavlink": `MavlinkLink`s sharing one `MavlinkNetwork`, each taking the autopilot on its
    URL (or the one with its system id, when `system_ids` are given). A link on a network other
    than 0 is named "px4:net<N>:<id>".
    """
    kind = link_kind(mavsdk, len(urls))
    ids = list(system_ids) if system_ids is not None else [None] * len(urls)
    if len(ids) != len(urls):
        raise ValueError(f"{len(ids)} system ids for {len(urls)} URLs")
    if kind == "pymavlink":
        from gcs_plugin.links.mavlink_link import MavlinkLink
        from gcs_plugin.links.mavlink_network import MavlinkNetwork

        net = MavlinkNetwork(network)
        return [MavlinkLink(u, system_id=i, network=net, **link_kw)
                for u, i in zip(urls, ids, strict=True)], net
    if kind == "per_vehicle":
        return [PX4Link(u, system_id=i, network=network, **link_kw)
                for u, i in zip(urls, ids, strict=True)], None
    if system_ids is None:
        raise ValueError("pooled MAVSDK instances need the vehicles' system ids")
    pool = MavsdkPool(pool_size)
    links = [PX4Link(u, system_id=i, host=pool.next_host(), network=network, **link_kw)
             for u, i in zip(urls, ids, strict=True)]
    return links, pool


class PX4Link(PX4Telemetry, PX4Parameters, PX4MissionTransfer):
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
        network: int = 0,
    ) -> None:
        self.url = url
        self.network = network  # the MAVLink network it talks on (mission.networks)
        self.system_id = system_id or 0
        self._expected_system_id = system_id
        self.name = name or link_name(system_id, network, url)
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
                self._own_mavsdk = Mavsdk(gcs_configuration())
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
            self.name = link_name(sysid, self.network, self.url)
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

    # ----------------------------------------------------------------- RTCM corrections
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
        accepted by the simulated vehicles, the plain parameter path works on both). The value
        is read back before the take-off, and set again when it did not hold: on PX4 SITL
        under load a set reported done still left PX4 at its 2.5 m default (3 of 10 flights,
        px4.log "Using default takeoff altitude: 2.5 m")."""
        want = float(alt_rel_home_m)
        for _ in range(3):
            await self.set_param("MIS_TAKEOFF_ALT", want, timeout_s)
            if abs(await self.get_param("MIS_TAKEOFF_ALT", timeout_s) - want) <= 0.01:
                break
        else:
            raise LinkError(self.name, "takeoff", f"MIS_TAKEOFF_ALT did not keep {want:.2f} m")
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
            if result in REJECTED_MISSION:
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
