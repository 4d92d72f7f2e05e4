"""Free local ports: the one home of "find a port nobody uses" for the sim, the ground station,
the benchmarks and the tests.

- `free_udp_ports(n)`: n distinct UDP ports the OS handed out (bound together, then released).
- `consecutive_free_udp_ports(n)`: a base port P with P..P+n-1 all free (for `--base-port P`).
- `free_tcp_port()`: one TCP port the OS handed out.
- `udp_port_free(port)`: whether a UDP port can be bound right now.
- `free_loopback_address(ports)`: a 127.x.y.z address on which every one of `ports` is free
  (for programs whose ports are fixed, e.g. CrazySim's 19850+).

"Free" means free a moment ago: another program may take a port before the caller binds it;
callers accept that race, as every free-port helper does. Never returns PX4 SITL's fixed ports
unless the OS hands them out.
"""

from __future__ import annotations

import random
import socket
from collections.abc import Iterable

from sim_harness.errors import SimConfigError


def free_udp_ports(n: int, host: str = "127.0.0.1") -> list[int]:
    """n distinct UDP ports that were free a moment ago (bound together, then released)."""
    socks: list[socket.socket] = []
    try:
        for _ in range(n):
            s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            socks.append(s)
            s.bind((host, 0))
        return [s.getsockname()[1] for s in socks]
    finally:
        for s in socks:
            s.close()


def udp_ports_free(ports: Iterable[int], host: str = "127.0.0.1") -> bool:
    """Whether every one of `ports` can be bound on `host` at once right now."""
    socks: list[socket.socket] = []
    try:
        for p in ports:
            s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            socks.append(s)
            s.bind((host, p))
        return True
    except OSError:
        return False
    finally:
        for s in socks:
            s.close()


def udp_port_free(port: int, host: str = "0.0.0.0") -> bool:
    """Whether UDP `port` can be bound on `host` (default: every interface) right now."""
    return udp_ports_free([port], host)


def consecutive_free_udp_ports(n: int, host: str = "127.0.0.1", tries: int = 200) -> int:
    """A base port P with P..P+n-1 free a moment ago (for `dronepaint sim --base-port P`)."""
    for _ in range(tries):
        (base,) = free_udp_ports(1, host)
        if base + n <= 65536 and udp_ports_free(range(base, base + n), host):
            return base
    raise SimConfigError(f"no run of {n} free UDP ports found on {host} in {tries} tries")


def free_tcp_port(host: str = "127.0.0.1") -> int:
    """A TCP port that was free a moment ago."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        return s.getsockname()[1]


def free_loopback_address(ports: Iterable[int], rng: random.Random | None = None,
                          tries: int = 100) -> str:
    """A 127.x.y.z address on which every one of `ports` was free a moment ago."""
    ports = list(ports)
    rng = rng or random.Random()
    for _ in range(tries):
        addr = f"127.{rng.randrange(1, 255)}.{rng.randrange(0, 256)}.{rng.randrange(1, 255)}"
        if udp_ports_free(ports, addr):
            return addr
    raise SimConfigError(f"no loopback address with ports {ports} free in {tries} tries")
