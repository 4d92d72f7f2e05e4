"""Where PX4 links' MAVSDK instances live when several links share them: one shared `Mavsdk`
(`MavsdkHost`, systems told apart by system id) and a few of them handed out round robin
(`MavsdkPool`, why a few and not one or one per vehicle: its docstring). `px4.px4_links` picks
per vehicle or pooled."""

from __future__ import annotations

import asyncio
import contextlib

from mavsdk.component_type import ComponentType
from mavsdk.mavsdk import Configuration, Mavsdk

from gcs_plugin.links.mavsdk_bridge import _post


def gcs_configuration() -> Configuration:
    """MAVSDK's configuration for a ground station (its own component type)."""
    return Configuration.create_with_component_type(ComponentType.GROUND_STATION)


class MavsdkHost:
    """One `Mavsdk` instance shared by several links; each link adds its own connection.

    Systems are told apart by system id, so every link on a shared host must know its vehicle's
    system id (`PX4Link(..., system_id=N)`).
    """

    def __init__(self) -> None:
        self._mavsdk = Mavsdk(gcs_configuration())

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
