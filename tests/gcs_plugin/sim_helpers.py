"""Helpers for gcs_plugin tests against sim_harness vehicles (real MAVSDK over UDP loopback)."""

from __future__ import annotations

import asyncio
import contextlib
import functools
from collections.abc import AsyncIterator, Callable, Coroutine, Sequence

import pymap3d

from gcs_plugin.links.mavsdk_bridge import route_mavsdk_log
from gcs_plugin.links.px4 import PX4Link
from mission.model import GeoPoint, MissionItem
from sim_harness.fleet import Fleet
from sim_harness.ports import free_udp_ports

route_mavsdk_log("ERROR")

NAV_WAYPOINT, NAV_LAND, DO_CHANGE_SPEED = 16, 21, 178


def waypoint_items(home: GeoPoint, points_enu_m: Sequence[tuple[float, float, float]],
                   speed_m_s: float = 2.0, acceptance_m: float = 0.3,
                   land: bool = False) -> list[MissionItem]:
    """NAV_WAYPOINTs (AMSL frame) at ENU points from `home`, a speed change after the first."""
    items: list[MissionItem] = []

    def add(**kw) -> None:
        items.append(MissionItem(seq=len(items), current=not items, **kw))

    for k, (e, n, u) in enumerate(points_enu_m):
        lat, lon, alt = pymap3d.enu2geodetic(e, n, u, home.lat_deg, home.lon_deg,
                                             home.alt_amsl_m)
        add(frame=5, command=NAV_WAYPOINT, param2=acceptance_m, x=round(lat * 1e7),
            y=round(lon * 1e7), z=float(alt))
        if k == 0:
            add(frame=2, command=DO_CHANGE_SPEED, param1=1.0, param2=speed_m_s, param3=-1.0)
    if land:
        e, n, _ = points_enu_m[-1]
        lat, lon, _ = pymap3d.enu2geodetic(e, n, 0, home.lat_deg, home.lon_deg, home.alt_amsl_m)
        add(frame=5, command=NAV_LAND, x=round(lat * 1e7), y=round(lon * 1e7),
            z=float(home.alt_amsl_m))
    return items


@contextlib.asynccontextmanager
async def sim_links(n: int, *, speedup: float = 5.0, faults: str | None = None,
                    connect: bool = True, **fleet_kw) -> AsyncIterator[tuple[Fleet, list]]:
    """A running Fleet of n vehicles on free ports and a connected, ready PX4Link for each."""
    ports = free_udp_ports(n)
    async with Fleet(n, ports=ports, speedup=speedup, faults=faults, **fleet_kw) as fleet:
        links = [PX4Link(f"udpin://127.0.0.1:{p}", system_id=i + 1) for i, p in enumerate(ports)]
        try:
            if connect:
                for link in links:
                    await link.connect(10.0)
                for link in links:
                    await link.wait_ready(20.0)
            yield fleet, links
        finally:
            for link in links:
                await link.close()


def async_test(fn: Callable[..., Coroutine]) -> Callable[..., None]:
    """Run an async test function with asyncio.run (the project has no pytest asyncio plugin)."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs) -> None:
        asyncio.run(fn(*args, **kwargs))

    return wrapper


class FleetThread:
    """A Fleet running on its own event loop in a background thread (for CLI tests, where the
    command under test runs `asyncio.run` itself)."""

    def __init__(self, n: int, **fleet_kw) -> None:
        import threading

        self.ports = free_udp_ports(n)
        self._kw = dict(fleet_kw, ports=self.ports)
        self._n = n
        self._ready = threading.Event()
        self._thread = threading.Thread(target=self._main, name="sim-fleet", daemon=True)
        self._loop: asyncio.AbstractEventLoop | None = None
        self._stop: asyncio.Event | None = None
        self.fleet: Fleet | None = None
        self.error: BaseException | None = None

    def _main(self) -> None:
        async def body() -> None:
            self._loop = asyncio.get_running_loop()
            self._stop = asyncio.Event()
            try:
                async with Fleet(self._n, **self._kw) as fleet:
                    self.fleet = fleet
                    self._ready.set()
                    await self._stop.wait()
            except BaseException as exc:  # reported to the test thread
                self.error = exc
                self._ready.set()

        asyncio.run(body())

    def urls(self) -> list[str]:
        return [f"udpin://127.0.0.1:{p}" for p in self.ports]

    def __enter__(self) -> FleetThread:
        self._thread.start()
        if not self._ready.wait(30.0) or self.error is not None:
            raise RuntimeError(f"simulated fleet did not start: {self.error!r}")
        return self

    def __exit__(self, *exc: object) -> None:
        if self._loop is not None and self._stop is not None:
            self._loop.call_soon_threadsafe(self._stop.set)
        self._thread.join(30.0)
