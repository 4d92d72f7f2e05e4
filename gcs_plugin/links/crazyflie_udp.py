"""A `udp://HOST:PORT` CRTP driver for cflib that keeps the CRTP channel, and its registration.

cflib 0.1.28's own `UdpDriver` cannot carry the protocol cflib speaks above it: on receive it
stores the whole header byte as the port (so the channel is always 0 and the port is wrong), on
send it drops the channel, and it UTF-8-encodes a `str` so bytes ≥ 0x80 become two bytes. Every
parameter, log and memory exchange needs the channel, so `udp://` URIs are served by this driver
instead, registered ahead of cflib's (`register()`; idempotent).

Wire format (the simulated Crazyflies of `sim_harness.crazyflie` speak it): one datagram per CRTP
packet = header byte (port << 4 | 0b1100 | channel) + payload + checksum (sum mod 256). The link
opens with FF 01 01 01 and closes with FF 01 02 02, cflib's UDP control bytes sent as raw bytes.
Each simulated drone has its own port, so several drones are several URIs; there is no radio
address in a UDP URI.
"""

from __future__ import annotations

import contextlib
import re
import socket
import threading
from urllib.parse import urlparse

import cflib.crtp
from cflib.crtp.crtpdriver import CRTPDriver
from cflib.crtp.crtpstack import CRTPPacket
from cflib.crtp.exceptions import WrongUriType

CONNECT = b"\xff\x01\x01\x01"
DISCONNECT = b"\xff\x01\x02\x02"
_lock = threading.Lock()


class CrtpUdpDriver(CRTPDriver):
    def __init__(self) -> None:
        super().__init__()
        self.needs_resending = True
        self._sock: socket.socket | None = None
        self._error_cb = None

    def connect(self, uri, radio_link_statistics_callback, link_error_callback):
        if not re.match(r"^udp://", uri):
            raise WrongUriType("Not an UDP URI")
        parsed = urlparse(uri)
        if parsed.hostname is None or parsed.port is None:
            raise WrongUriType(f"UDP URI needs host and port: {uri}")
        self._error_cb = link_error_callback
        self._addr = (parsed.hostname, parsed.port)
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._sock.connect(self._addr)
        self._sock.send(CONNECT)

    def receive_packet(self, wait=0):
        sock = self._sock
        if sock is None:
            return None
        try:
            sock.settimeout(None if wait < 0 else (wait if wait > 0 else 0.0))
            data = sock.recv(1024)
        except (TimeoutError, BlockingIOError, InterruptedError):
            return None
        except OSError:  # closed socket or ICMP unreachable: no packet
            return None
        if len(data) < 2 or sum(data[:-1]) % 256 != data[-1]:
            return None
        return CRTPPacket(data[0], data[1:-1])

    def send_packet(self, pk):
        sock = self._sock
        if sock is None:
            return
        raw = bytes([pk.header]) + bytes(pk.data)
        # UDP: a refused datagram is a lost packet; cflib resends what needs an answer
        with contextlib.suppress(OSError):
            sock.send(raw + bytes([sum(raw) % 256]))

    def close(self):
        sock, self._sock = self._sock, None
        if sock is not None:
            with contextlib.suppress(OSError):
                sock.send(DISCONNECT)
            sock.close()

    def get_name(self):
        return "udp"

    def get_status(self):
        return "DronePaint CRTP-over-UDP driver"

    def scan_interface(self, address=None):
        return []


def register() -> None:
    """Initialise cflib's drivers once and put `CrtpUdpDriver` first for `udp://` URIs."""
    with _lock:
        if not cflib.crtp.CLASSES:
            cflib.crtp.init_drivers()
        if CrtpUdpDriver not in cflib.crtp.CLASSES:
            cflib.crtp.CLASSES.insert(0, CrtpUdpDriver)
