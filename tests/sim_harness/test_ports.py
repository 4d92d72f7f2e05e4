"""sim_harness.ports: what it hands out can really be bound, and a taken port is seen as taken."""

from __future__ import annotations

import random
import socket

from sim_harness.ports import (
    consecutive_free_udp_ports,
    free_loopback_address,
    free_tcp_port,
    free_udp_ports,
    udp_port_free,
    udp_ports_free,
)


def _bind_udp(host: str, ports) -> list[socket.socket]:
    socks = []
    for p in ports:
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        socks.append(s)
        s.bind((host, p))
    return socks


def test_free_udp_ports_are_distinct_and_bindable_together():
    ports = free_udp_ports(6)
    assert len(set(ports)) == 6
    for s in _bind_udp("127.0.0.1", ports):
        s.close()


def test_a_bound_port_is_not_free_and_is_free_again_once_released():
    (held,) = _bind_udp("127.0.0.1", [0])
    port = held.getsockname()[1]
    assert not udp_port_free(port, "127.0.0.1")
    assert not udp_ports_free([free_udp_ports(1)[0], port])
    held.close()
    assert udp_port_free(port, "127.0.0.1")


def test_consecutive_block_is_bindable_together():
    base = consecutive_free_udp_ports(5)
    assert base >= 1024 and base + 4 <= 65535
    for s in _bind_udp("127.0.0.1", range(base, base + 5)):
        s.close()


def test_free_tcp_port_can_listen():
    port = free_tcp_port()
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", port))
        s.listen(1)


def test_loopback_address_skips_an_address_where_a_port_is_taken():
    ports = free_udp_ports(2)
    rng = random.Random(7)
    first = f"127.{rng.randrange(1, 255)}.{rng.randrange(0, 256)}.{rng.randrange(1, 255)}"
    assert free_loopback_address(ports, random.Random(7)) == first  # the first candidate
    (blocker,) = _bind_udp(first, ports[1:])
    try:
        addr = free_loopback_address(ports, random.Random(7))
        assert addr != first and addr.startswith("127.")
        for s in _bind_udp(addr, ports):
            s.close()
    finally:
        blocker.close()
