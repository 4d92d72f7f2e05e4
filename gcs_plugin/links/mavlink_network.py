"""The ground station's side of one MAVLink network in pymavlink: UDP sockets on the event loop.

Why not MAVSDK here: past a few dozen vehicles one MAVSDK process stops keeping up (README "MAVSDK
instances", measured: at 80–100 vehicles telemetry fell to 4–7 Hz of 10, heartbeats timed out
and no parameter read was answered, with any pool size), so large swarms talk MAVLink directly:
one `MavlinkNetwork` per network, one `MavlinkPort` (an asyncio DatagramProtocol, one pymavlink
parser) per URL, and no thread at all — every datagram is parsed and handed to its vehicle's
`MavlinkLink` (`links.mavlink_link`) in the loop.

A port serves the vehicles heard on it, told apart by system id (`MavlinkPort.claim`); a link
without a known system id takes the first autopilot heard on its port. URLs as MAVSDK's:
`udpin://HOST:PORT` (listen; replies go to where the vehicle last sent from) and
`udpout://HOST:PORT` (send there first, from an ephemeral port). One task per network sends the
ground station's HEARTBEAT (1 Hz, MAV_TYPE_GCS) on every port with a peer and runs each link's
`tick` (20 Hz: offboard setpoints repeated, lost links noticed).
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
from collections.abc import Callable
from typing import Any

from pymavlink.dialects.v20 import common as mavlink

from gcs_plugin.errors import LinkError

log = logging.getLogger(__name__)

#: the ground station's own MAVLink address (QGroundControl's system id, MAV_COMP_ID_MISSIONPLANNER)
GCS_SYSTEM_ID = 255
GCS_COMPONENT_ID = 190
HEARTBEAT_S = 1.0
TICK_S = 0.05


def parse_udp_url(url: str) -> tuple[str, str, int]:
    """("in" | "out", host, port) of udpin://HOST:PORT / udpout://HOST:PORT; LinkError else."""
    scheme, sep, rest = url.partition("://")
    host, _, port = rest.rpartition(":")
    if not sep or scheme not in ("udpin", "udpout") or not host or not port.isdigit() \
            or not 0 < int(port) < 65536:
        raise LinkError(url, "connect", "pymavlink links take udpin://HOST:PORT or "
                                        "udpout://HOST:PORT")
    return scheme.removeprefix("udp"), host, int(port)


class MavlinkPort(asyncio.DatagramProtocol):
    """One UDP socket of a network: parses every datagram and hands each message to the handler
    of its system id (`claim`); unclaimed autopilot heartbeats go to `waiting` links."""

    def __init__(self, url: str) -> None:
        self.url = url
        self.direction, self.host, self.port = parse_udp_url(url)
        self.peer: tuple[str, int] | None = (self.host, self.port) \
            if self.direction == "out" else None
        self.mav = mavlink.MAVLink(None, srcSystem=GCS_SYSTEM_ID, srcComponent=GCS_COMPONENT_ID)
        self.mav.robust_parsing = True
        self.handlers: dict[int, Callable[[Any], None]] = {}
        self.waiting: list[Callable[[int], bool]] = []
        self.transport: asyncio.DatagramTransport | None = None
        self.datagrams = 0

    def connection_made(self, transport) -> None:
        self.transport = transport

    def datagram_received(self, data: bytes, addr) -> None:
        self.datagrams += 1
        if self.direction == "in":
            self.peer = addr
        try:
            msgs = self.mav.parse_buffer(data) or ()
        except mavlink.MAVError:
            return
        for msg in msgs:
            sid = msg.get_srcSystem()
            handler = self.handlers.get(sid)
            if handler is None and self.waiting and msg.get_msgId() == 0 \
                    and msg.get_srcComponent() == mavlink.MAV_COMP_ID_AUTOPILOT1:
                self.waiting = [w for w in self.waiting if not w(sid)]
                handler = self.handlers.get(sid)
            if handler is not None:
                handler(msg)

    def error_received(self, exc) -> None:  # ICMP port unreachable and the like
        log.debug("%s: %s", self.url, exc)

    def claim(self, system_id: int, handler: Callable[[Any], None]) -> None:
        if system_id in self.handlers:
            raise LinkError(self.url, "connect", f"system id {system_id} is already connected "
                                                 f"on {self.url}")
        self.handlers[system_id] = handler

    def release(self, system_id: int) -> None:
        self.handlers.pop(system_id, None)

    def send(self, msg) -> bool:
        """Pack and send one message to the port's peer; False when no peer is known yet."""
        if self.transport is None or self.peer is None:
            return False
        self.transport.sendto(msg.pack(self.mav), self.peer)
        return True


class MavlinkNetwork:
    """The ports of one network, its GCS heartbeat and its links' ticks (module docstring)."""

    def __init__(self, network: int = 0) -> None:
        self.network = network
        self.ports: dict[str, MavlinkPort] = {}
        self.links: set = set()        # connected links (ticked)
        self.members: set = set()      # every link made on this network (attach/detach)
        self._task: asyncio.Task | None = None
        self._opening: dict[str, asyncio.Future] = {}

    async def open(self, url: str) -> MavlinkPort:
        """The port for `url`, its socket opened on first use."""
        if url in self.ports:
            return self.ports[url]
        if url in self._opening:
            return await asyncio.shield(self._opening[url])
        loop = asyncio.get_running_loop()
        fut = self._opening[url] = loop.create_future()
        try:
            port = MavlinkPort(url)
            kw = ({"local_addr": (port.host, port.port)} if port.direction == "in"
                  else {"remote_addr": (port.host, port.port)})
            try:
                await loop.create_datagram_endpoint(lambda: port, **kw)
            except OSError as exc:
                raise LinkError(url, "connect", f"cannot open {url}: {exc}") from exc
            self.ports[url] = port
            fut.set_result(port)
        except BaseException as exc:
            fut.set_exception(exc)
            fut.exception()  # retrieved: no "never retrieved" warning when nobody else waits
            raise
        finally:
            del self._opening[url]
        if self._task is None:
            self._task = loop.create_task(self._run(), name=f"mavlink-network-{self.network}")
        return port

    def add(self, link) -> None:
        self.links.add(link)

    def remove(self, link) -> None:
        self.links.discard(link)

    def attach(self, link) -> None:
        self.members.add(link)

    def detach(self, link) -> None:
        """A link is closed; the network closes itself with its last one."""
        self.members.discard(link)
        self.links.discard(link)
        if not self.members:
            self.close()

    async def _run(self) -> None:
        loop = asyncio.get_running_loop()
        next_beat = loop.time()
        while True:
            now = loop.time()
            if now >= next_beat:
                next_beat = now + HEARTBEAT_S
                beat = mavlink.MAVLink_heartbeat_message(
                    mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0,
                    mavlink.MAV_STATE_ACTIVE, 3)
                for port in self.ports.values():
                    port.send(beat)
            for link in list(self.links):
                try:
                    link.tick(now)
                except Exception:  # one link's bug must not stop the others' heartbeat
                    log.exception("%s: tick failed", getattr(link, "name", link))
            await asyncio.sleep(TICK_S)

    def close(self) -> None:
        """Stop the heartbeat and close every socket (the links are gone or closed)."""
        task, self._task = self._task, None
        if task is not None:
            task.cancel()
        for port in self.ports.values():
            if port.transport is not None:
                with contextlib.suppress(Exception):
                    port.transport.close()
        self.ports.clear()
