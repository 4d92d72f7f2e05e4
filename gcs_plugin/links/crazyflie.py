"""Crazyflies through cflib: `CrazyflieLink` implements `VehicleLink` for the indoor setup.

Kept as one module of ~430 lines (30 of them this docstring) for one job, the link itself:
its connection, telemetry log blocks and commands share one cflib handle and the state they
report together (mode, flying, locked, light); a split would scatter that state. The trajectory
runner and the broadcast, which stand on their own, are modules of their own.

URIs: `radio://0/80/2M/E7E7E7E7E7` (Crazyradio) and `udp://HOST:PORT` (CrazySim or the simulated
Crazyflies of `sim_harness.crazyflie`), both served by stock cflib's own drivers (≥ 0.1.34: its UDP
driver speaks raw CRTP, one packet per datagram). cflib is threaded: its
callbacks are posted to the asyncio loop, blocking calls run in the default executor, and every
wait has a timeout raising `LinkTimeout` (other failures `LinkError`/`CommandDenied`) naming the
vehicle (`name`, "cf:<uri tail>") and the step.

Frame: the motion-capture world frame, metres, x/y horizontal, z up (reported as `pos_enu_m`);
there is no GPS, so `home()`, `goto(GeoPoint)` and MAVLink missions are refused (`CommandDenied`) —
use `goto_m`, `upload_trajectory` / `fly_trajectory`.

Flying a drawing (`upload_trajectory`, `start_mission`, `mark_started`, `fly_trajectory`) is
`crazyflie_trajectories`' mixin; a synchronized start by broadcast and cflib's driver set-up are
`crazyflie_broadcast`'s (`CrazyflieBroadcaster`, also importable from here).

Telemetry: log blocks `stateEstimate.x/y/z/vx/vy/vz` every `telemetry_period_ms` and
`pm.vbat`, `pm.batteryLevel`, `supervisor.info` every 500 ms; link quality is cflib's link
statistics (latency of its echo pings, radio link quality when on a radio) in `link_quality`.
"""

from __future__ import annotations

import asyncio
import contextlib
import time
from collections.abc import AsyncIterator, Callable, Sequence
from dataclasses import dataclass

from cflib.crazyflie import Crazyflie
from cflib.crazyflie.log import LogConfig

from gcs_plugin.errors import CommandDenied, LinkError, LinkTimeout
from gcs_plugin.links.base import (
    BatterySample,
    MissionProgress,
    PositionSample,
    VehicleStatus,
    VelocitySample,
)
from gcs_plugin.links.crazyflie_broadcast import CrazyflieBroadcaster, init_cflib_drivers
from gcs_plugin.links.crazyflie_trajectories import CrazyflieTrajectories
from gcs_plugin.links.mavsdk_bridge import Broadcast, _post
from mission.crazyflie_trajectory import CrazyflieTrajectoryPlan
from mission.model import GeoPoint, MissionItem

__all__ = ["CrazyflieBroadcaster", "CrazyflieLink", "LinkQualitySample", "init_cflib_drivers"]

SOLID_EFFECT = 7
_SUP_IS_FLYING = 1 << 4
_SUP_IS_LOCKED = 1 << 6


@dataclass(frozen=True)
class LinkQualitySample:
    """`latency_ms` of cflib's echo pings; `quality_percent` only on a radio link (else None)."""

    t_s: float
    latency_ms: float | None
    quality_percent: float | None


def _link_error_summary(msg: str) -> str:
    """cflib's multi-line link error (message, exception, traceback) as one line."""
    lines = [ln.strip() for ln in msg.splitlines() if ln.strip()]
    if not lines:
        return "failed"
    exc = next((ln for ln in lines[1:] if ln.startswith("Exception")), None)
    return lines[0] if exc is None else f"{lines[0]}: {exc.split(':', 1)[-1].strip()}"


def _uri_name(uri: str) -> str:
    tail = uri.rstrip("/").split("/")[-1]
    return f"cf:{tail}"


class CrazyflieLink(CrazyflieTrajectories):
    """One Crazyflie; see the module docstring for URIs, the frame and the telemetry."""

    def __init__(
        self,
        uri: str,
        *,
        name: str | None = None,
        system_id: int = 0,
        group_mask: int = 0,
        telemetry_period_ms: int = 50,
        takeoff_speed_m_s: float = 0.5,
        land_speed_m_s: float = 0.3,
        light_lead_s: float = 0.0,
        clock: Callable[[], float] = time.time,
        crazyflie_factory: Callable[[], Crazyflie] | None = None,
    ) -> None:
        self.uri = uri
        self.name = name or _uri_name(uri)
        self.system_id = system_id
        self.group_mask = group_mask
        self._period_ms = telemetry_period_ms
        self._takeoff_speed = takeoff_speed_m_s
        self._land_speed = land_speed_m_s
        self.light_lead_s = light_lead_s
        self._clock = clock
        self._factory = crazyflie_factory or (lambda: Crazyflie(rw_cache=None))
        self.cf: Crazyflie | None = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self._connected = False
        self._plan: CrazyflieTrajectoryPlan | None = None
        self._uploaded: dict[int, int] = {}  # chunk index -> memory half
        self._runner: asyncio.Task | None = None
        self._flying = False
        self._locked = False
        self._light_on = False
        self._mode = "IDLE"
        self._logs: list[LogConfig] = []
        self._mem_waiters: dict[int, asyncio.Future] = {}  # start address -> write done
        self._generation = 0  # bumped when a running plan is stopped

    # ----- connection -----
    async def connect(self, timeout_s: float = 20.0) -> None:
        init_cflib_drivers()
        loop = self._loop = asyncio.get_running_loop()
        self.position_hub: Broadcast[PositionSample] = Broadcast(loop)
        self.velocity_hub: Broadcast[VelocitySample] = Broadcast(loop)
        self.battery_hub: Broadcast[BatterySample] = Broadcast(loop)
        self.status_hub: Broadcast[VehicleStatus] = Broadcast(loop)
        self.progress_hub: Broadcast[MissionProgress] = Broadcast(loop)
        self.link_quality_hub: Broadcast[LinkQualitySample] = Broadcast(loop)
        done: asyncio.Future = loop.create_future()

        def settle(ok: bool, msg: str) -> None:
            if not done.done():
                done.set_result((ok, msg))

        cf = self.cf = self._factory()
        cf.fully_connected.add_callback(lambda uri: _post(loop, settle, True, ""))
        cf.connection_failed.add_callback(lambda uri, msg: _post(loop, settle, False, str(msg)))
        cf.connection_lost.add_callback(lambda uri, msg: _post(loop, self._on_lost, str(msg)))
        cf.link_statistics.latency_updated.add_callback(
            lambda ms: _post(loop, self._on_latency, float(ms))
        )
        cf.link_statistics.link_quality_updated.add_callback(
            lambda q: _post(loop, self._on_quality, float(q))
        )
        await loop.run_in_executor(None, cf.open_link, self.uri)
        try:
            ok, msg = await asyncio.wait_for(done, timeout_s)
        except TimeoutError:
            await self._abort_open()
            raise LinkTimeout(self.name, "connect", timeout_s) from None
        if not ok:
            await self._abort_open()
            raise LinkError(self.name, "connect", _link_error_summary(msg))
        self._connected = True
        cf.mem.mem_write_cb.add_callback(
            lambda mem, addr: _post(loop, self._on_mem_written, addr, True)
        )
        cf.mem.mem_write_failed_cb.add_callback(
            lambda mem, addr: _post(loop, self._on_mem_written, addr, False)
        )
        cf.high_level_commander.set_group_mask(self.group_mask)
        self._start_logs()

    async def _abort_open(self) -> None:
        cf, self.cf = self.cf, None
        if cf is not None:
            await asyncio.get_running_loop().run_in_executor(None, cf.close_link)

    def _on_mem_written(self, addr: int, ok: bool) -> None:
        fut = self._mem_waiters.get(addr)
        if fut is not None and not fut.done():
            fut.set_result(ok)

    def _start_logs(self) -> None:
        cf = self.cf
        assert cf is not None
        toc = cf.log.toc

        def have(name: str) -> bool:
            return toc.get_element_by_complete_name(name) is not None

        pos = LogConfig(name="dp_state", period_in_ms=self._period_ms)
        for v in ("x", "y", "z", "vx", "vy", "vz"):
            pos.add_variable(f"stateEstimate.{v}", "float")
        stat = LogConfig(name="dp_status", period_in_ms=500)
        stat.add_variable("pm.vbat", "float")
        for var, kind in (("pm.batteryLevel", "uint8_t"), ("supervisor.info", "uint16_t")):
            if have(var):
                stat.add_variable(var, kind)
        loop = self._loop
        for lc, cb in ((pos, self._on_state), (stat, self._on_status)):
            lc.data_received_cb.add_callback(lambda ts, d, _lc, cb=cb: _post(loop, cb, d))
            try:
                cf.log.add_config(lc)
            except (KeyError, AttributeError) as exc:
                raise LinkError(self.name, "telemetry", f"log block {lc.name}: {exc}") from exc
            lc.start()
            self._logs.append(lc)

    def _on_state(self, d: dict) -> None:
        t = self._clock()
        p = (d["stateEstimate.x"], d["stateEstimate.y"], d["stateEstimate.z"])
        self.position_hub.publish(PositionSample(t, None, None, None, p[2], p))
        v = (d["stateEstimate.vx"], d["stateEstimate.vy"], d["stateEstimate.vz"])
        self.velocity_hub.publish(VelocitySample(t, v))

    def _on_status(self, d: dict) -> None:
        t = self._clock()
        level = d.get("pm.batteryLevel")
        frac = None if level is None else level / 100.0
        self.battery_hub.publish(BatterySample(t, float(d["pm.vbat"]), frac))
        info = d.get("supervisor.info")
        if info is not None:
            self._flying = bool(info & _SUP_IS_FLYING)
            self._locked = bool(info & _SUP_IS_LOCKED)
        self._publish_status()

    def _publish_status(self) -> None:
        mode = "EMERGENCY" if self._locked else self._mode
        self.status_hub.publish(
            VehicleStatus(self._clock(), mode, not self._locked, self._flying, self._light_on)
        )

    def _on_latency(self, ms: float) -> None:
        last = self.link_quality_hub.latest
        q = last.quality_percent if last else None
        self.link_quality_hub.publish(LinkQualitySample(self._clock(), ms, q))

    def _on_quality(self, q: float) -> None:
        last = self.link_quality_hub.latest
        ms = last.latency_ms if last else None
        self.link_quality_hub.publish(LinkQualitySample(self._clock(), ms, q))

    def _on_lost(self, msg: str) -> None:
        self._connected = False
        self._mode = "LINK_LOST"
        self._publish_status()

    @property
    def is_connected(self) -> bool:
        return self._connected

    @property
    def protocol_version(self) -> int:
        """The CRTP protocol version the drone reported when connecting (-1 before)."""
        return -1 if self.cf is None else int(self.cf.platform.get_protocol_version())

    def _require(self, step: str) -> Crazyflie:
        if self.cf is None or not self._connected:
            raise LinkError(self.name, step, "not connected")
        return self.cf

    async def wait_ready(self, timeout_s: float = 30.0) -> None:
        self._require("wait_ready")
        try:
            await self.position_hub.wait_for(lambda p: True, timeout_s)
            await self.battery_hub.wait_for(lambda b: True, timeout_s)
        except TimeoutError:
            raise LinkTimeout(self.name, "wait_ready", timeout_s) from None

    async def close(self) -> None:
        if self._runner is not None:
            self._runner.cancel()
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await self._runner
        cf, self.cf = self.cf, None
        self._connected = False
        if cf is not None:
            for lc in self._logs:
                with contextlib.suppress(Exception):
                    lc.delete()
            await asyncio.get_running_loop().run_in_executor(None, cf.close_link)

    # ----- telemetry -----
    def positions(self) -> AsyncIterator[PositionSample]:
        return self.position_hub.stream()

    def velocities(self) -> AsyncIterator[VelocitySample]:
        return self.velocity_hub.stream()

    def batteries(self) -> AsyncIterator[BatterySample]:
        return self.battery_hub.stream()

    def statuses(self) -> AsyncIterator[VehicleStatus]:
        return self.status_hub.stream()

    def mission_progress(self) -> AsyncIterator[MissionProgress]:
        return self.progress_hub.stream()

    def link_quality(self) -> AsyncIterator[LinkQualitySample]:
        return self.link_quality_hub.stream()

    def position_m(self) -> tuple[float, float, float] | None:
        p = self.position_hub.latest if self.cf is not None else None
        return None if p is None else p.pos_enu_m

    # ----- things a Crazyflie has not -----
    async def home(self) -> GeoPoint:
        raise CommandDenied(self.name, "home", "indoor Crazyflie: no geodetic home (mocap frame)")

    async def upload_mission(self, items: Sequence[MissionItem], timeout_s: float = 60.0) -> None:
        raise CommandDenied(self.name, "upload_mission", "Crazyflie flies trajectories, not "
                            "MAVLink missions: use upload_trajectory")  # fmt: skip

    async def upload_geofence(self, items: Sequence[MissionItem], timeout_s: float = 30.0) -> None:
        raise CommandDenied(self.name, "upload_geofence", "indoor box is checked at planning "
                            "(mission.indoor); the Crazyflie has no fence")  # fmt: skip

    async def goto(self, target: GeoPoint, yaw_deg: float = 0.0, timeout_s: float = 10.0) -> None:
        raise CommandDenied(self.name, "goto", "no GPS indoors: use goto_m")

    async def resume(self, timeout_s: float = 10.0) -> None:
        raise CommandDenied(self.name, "resume", "a held Crazyflie trajectory cannot resume")

    # ----- commands -----
    async def arm(self, timeout_s: float = 10.0) -> None:
        self._require("arm").supervisor.send_arming_request(True)

    def send_extpose(self, pos_m: Sequence[float], quat_xyzw: Sequence[float]) -> None:
        """External pose (mocap frame; quaternion x, y, z, w) for the drone's estimator."""
        cf = self._require("send_extpose")
        cf.extpos.send_extpose(*(float(v) for v in pos_m), *(float(v) for v in quat_xyzw))

    async def emergency_stop(self) -> None:
        """Cut the motors now (the drone falls; the firmware stays locked until rebooted)."""
        cf = self._require("emergency_stop")
        self._cancel_runner()
        cf.supervisor.send_emergency_stop()  # protocol ≥ 12; cflib falls back below that
        self._mode = "EMERGENCY"
        self._publish_status()

    async def takeoff(self, alt_rel_home_m: float, timeout_s: float = 30.0) -> None:
        cf = self._require("takeoff")
        if alt_rel_home_m <= 0:
            raise CommandDenied(self.name, "takeoff", f"height {alt_rel_home_m} m must be > 0")
        z0 = (self.position_m() or (0.0, 0.0, 0.0))[2]
        duration = max(abs(alt_rel_home_m - z0) / self._takeoff_speed, 1.0)
        cf.high_level_commander.takeoff(alt_rel_home_m, duration)
        self._mode = "TAKEOFF"
        await self._wait_position("takeoff", lambda p: abs(p[2] - alt_rel_home_m) < 0.05,
                                  max(timeout_s, duration + 2.0))  # fmt: skip
        self._mode = "HOVER"
        self._publish_status()

    async def _wait_position(self, step: str, pred, timeout_s: float) -> None:
        try:
            await self.position_hub.wait_for(lambda s: pred(s.pos_enu_m), timeout_s)
        except TimeoutError:
            raise LinkTimeout(self.name, step, timeout_s) from None

    async def goto_m(self, pos_m: Sequence[float], duration_s: float, yaw_rad: float = 0.0,
                     wait: bool = True, tolerance_m: float = 0.05) -> None:  # fmt: skip
        """Fly to `pos_m` (mocap frame) in `duration_s` with the high-level commander."""
        cf = self._require("goto_m")
        x, y, z = (float(v) for v in pos_m)
        cf.high_level_commander.go_to(x, y, z, yaw_rad, duration_s)
        self._mode = "GOTO"
        if wait:
            target = (x, y, z)
            await self._wait_position(
                "goto_m", lambda p: sum((a - b) ** 2 for a, b in zip(p, target, strict=True))
                ** 0.5 < tolerance_m, duration_s + 5.0)  # fmt: skip
            self._mode = "HOVER"

    async def hold(self, timeout_s: float = 10.0) -> None:
        """Stop the trajectory and hover where the drone is."""
        cf = self._require("hold")
        self._cancel_runner()
        p = self.position_m()
        if p is None:
            raise CommandDenied(self.name, "hold", "position unknown")
        cf.high_level_commander.go_to(p[0], p[1], p[2], 0.0, 1.0)
        self._mode = "HOVER"
        await self._set_light(None)

    async def land(self, timeout_s: float = 10.0) -> None:
        cf = self._require("land")
        self._cancel_runner()
        z = (self.position_m() or (0.0, 0.0, 1.0))[2]
        cf.high_level_commander.land(0.0, max(z / self._land_speed, 1.0))
        self._mode = "LAND"
        await self._set_light(None)
        self._publish_status()

    async def return_to_launch(self, timeout_s: float = 10.0) -> None:
        """Indoors: land where the drone is (there is no recorded launch point to return to)."""
        await self.land(timeout_s)

    async def set_position_setpoint(self, pos_enu_m, vel_enu_m_s=None, acc_enu_m_s2=None) -> None:
        cf = self._require("set_position_setpoint")
        cf.commander.send_position_setpoint(*(float(v) for v in pos_enu_m), 0.0)

    async def start_offboard(self, timeout_s: float = 10.0) -> None:
        self._require("start_offboard")
        self._mode = "OFFBOARD"

    async def stop_offboard(self, timeout_s: float = 10.0) -> None:
        self._require("stop_offboard").commander.send_notify_setpoint_stop()
        self._mode = "HOVER"

    # ----- LED ring -----
    async def set_light(self, on: bool, color_rgb: tuple[int, int, int] | None = None,
                        rgb_sets: tuple[int, int, int] | None = None,
                        timeout_s: float = 5.0) -> None:
        """The `VehicleLink` light: the LED ring in `color_rgb` (white by default) or off."""
        await self._set_light((color_rgb or (255, 255, 255)) if on else None)

    async def _set_light(self, rgb: tuple[int, int, int] | None) -> None:
        """Colour on (solid effect) or off; the writes queue in cflib's parameter thread."""
        cf = self.cf
        if cf is None or not self._connected:
            return
        loop = asyncio.get_running_loop()

        def write() -> None:
            if rgb is None:
                cf.param.set_value("ring.effect", 0)
            else:
                for ch, v in zip(("Red", "Green", "Blue"), rgb, strict=True):
                    cf.param.set_value(f"ring.solid{ch}", int(v))
                cf.param.set_value("ring.effect", SOLID_EFFECT)

        try:
            await loop.run_in_executor(None, write)
        except (KeyError, AttributeError) as exc:
            raise LinkError(self.name, "light", f"LED ring parameters: {exc}") from exc
        self._light_on = rgb is not None
        self._publish_status()
