"""UDP transport of one simulated vehicle: an asyncio DatagramProtocol, as PX4 SITL does it.

PX4 SITL instance i binds a local UDP port and sends to 127.0.0.1:14540+i (the "offboard API"
link) and 14550 (the ground-station link). A client listening there (`udpin://0.0.0.0:14540`)
answers to the address the vehicle's datagrams came from. Here the vehicle binds an ephemeral
local port, sends every datagram to its fixed targets and to every peer address that has sent it
a datagram (the way PX4 learns its partner), and hands incoming datagrams to a callback.

Fault injection sits here: a `LinkFaultFilter` drops datagrams (loss, outages, silence) in both
directions and delays them (latency, wall time) through `loop.call_later`.
"""

from __future__ import annotations

import asyncio
from collections.abc import Callable

from sim_harness.faults import LinkFaultFilter, VehicleFaults

__all__ = ["VehicleTransport", "open_vehicle_transport"]

Address = tuple[str, int]


class VehicleTransport(asyncio.DatagramProtocol):
    """Datagram endpoint of one vehicle; `on_datagram(data, addr)` gets each passing datagram."""

    def __init__(
        self,
        targets: list[Address],
        on_datagram: Callable[[bytes, Address], None],
        vehicle_time_s: Callable[[], float],
        link_filter: LinkFaultFilter | None = None,
    ) -> None:
        self._targets = list(targets)
        self._peers: list[Address] = []
        self._on_datagram = on_datagram
        self._vehicle_time_s = vehicle_time_s
        self._filter = link_filter or LinkFaultFilter(VehicleFaults())
        self._transport: asyncio.DatagramTransport | None = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self.sent_datagrams = 0
        self.received_datagrams = 0
        self.dropped_datagrams = 0

    # --- asyncio protocol -------------------------------------------------------------
    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        self._transport = transport  # type: ignore[assignment]  # a _SelectorDatagramTransport
        self._loop = asyncio.get_running_loop()

    def datagram_received(self, data: bytes, addr: Address) -> None:
        addr = (addr[0], addr[1])
        if not self._filter.passes(self._vehicle_time_s(), inbound=True):
            self.dropped_datagrams += 1
            return
        self.received_datagrams += 1
        if addr not in self._peers and addr not in self._targets:
            self._peers.append(addr)
        delay = self._filter.latency_s
        if delay > 0.0 and self._loop is not None:
            self._loop.call_later(delay, self._on_datagram, data, addr)
        else:
            self._on_datagram(data, addr)

    def error_received(self, exc: Exception) -> None:
        # ICMP port unreachable when nobody listens on a target yet: normal for UDP, ignore.
        pass

    # --- sending --------------------------------------------------------------------
    @property
    def local_address(self) -> Address:
        if self._transport is None:
            raise RuntimeError("transport not open")
        host, port = self._transport.get_extra_info("sockname")[:2]
        return host, port

    @property
    def destinations(self) -> list[Address]:
        return self._targets + [p for p in self._peers if p not in self._targets]

    def send(self, data: bytes) -> None:
        """Send one datagram to every target and known peer (subject to faults)."""
        if self._transport is None or self._transport.is_closing():
            return
        if not self._filter.passes(self._vehicle_time_s()):
            self.dropped_datagrams += 1
            return
        delay = self._filter.latency_s
        if delay > 0.0 and self._loop is not None:
            self._loop.call_later(delay, self._send_now, data)
        else:
            self._send_now(data)

    def _send_now(self, data: bytes) -> None:
        if self._transport is None or self._transport.is_closing():
            return
        for addr in self.destinations:
            self._transport.sendto(data, addr)
            self.sent_datagrams += 1

    def close(self) -> None:
        if self._transport is not None:
            self._transport.close()


async def open_vehicle_transport(
    targets: list[Address],
    on_datagram: Callable[[bytes, Address], None],
    vehicle_time_s: Callable[[], float],
    link_filter: LinkFaultFilter | None = None,
    bind: Address = ("127.0.0.1", 0),
) -> VehicleTransport:
    """Bind a UDP socket (ephemeral port by default) and return the vehicle's transport."""
    loop = asyncio.get_running_loop()
    _, protocol = await loop.create_datagram_endpoint(
        lambda: VehicleTransport(targets, on_datagram, vehicle_time_s, link_filter),
        local_addr=bind,
    )
    return protocol
