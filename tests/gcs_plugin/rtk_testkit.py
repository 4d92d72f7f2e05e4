"""Test kit for RTK corrections: real RTCM3 frames made with pyrtcm, and a real NTRIP caster
(pygnssutils' SocketServer in NTRIP mode, mountpoint "pygnssutils") on a free loopback port
that can be dropped and brought back, recording every byte it served.

Frames: the payloads are bit-packed here from the RTCM 10403.3 field tables (1005 station
ARP; MSM7 1077 GPS / 1087 GLONASS / 1097 Galileo with a satellite and cell mask), then
`pyrtcm.RTCMMessage(payload).serialize()` adds the header and CRC-24Q and
`pyrtcm.RTCMReader.parse` must read them back: frames pyrtcm accepts field by field.
"""

from __future__ import annotations

import contextlib
import queue
import socket
import threading
from dataclasses import dataclass, field

import numpy as np
from pygnssutils.socket_server import ClientHandler, SocketServer
from pyrtcm import RTCMMessage, RTCMReader

from sim_harness.ports import free_tcp_port

USER, PASSWORD, MOUNT = "show", "s3cret", "pygnssutils"


class _Bits:
    def __init__(self) -> None:
        self.v, self.n = 0, 0

    def put(self, value: int, nbits: int) -> None:
        self.v = (self.v << nbits) | (int(value) & ((1 << nbits) - 1))
        self.n += nbits

    def payload(self) -> bytes:
        pad = (-self.n) % 8
        return (self.v << pad).to_bytes((self.n + pad) // 8, "big")


def _frame(bits: _Bits) -> bytes:
    raw = RTCMMessage(payload=bits.payload()).serialize()
    RTCMReader.parse(raw, validate=1)   # pyrtcm reads it back (raises otherwise)
    return raw


def msg_1005(station: int = 7, ecef_m=(4_331_297.0, 567_555.0, 4_633_133.0)) -> bytes:
    b = _Bits()
    b.put(1005, 12)
    b.put(station, 12)
    b.put(0, 6)                      # ITRF realization year
    for _ in range(3):
        b.put(1, 1)                  # GPS, GLONASS, Galileo indicators
    b.put(0, 1)                      # reference-station indicator
    b.put(round(ecef_m[0] * 1e4), 38)
    b.put(0, 1)                      # single receiver oscillator
    b.put(0, 1)                      # reserved
    b.put(round(ecef_m[1] * 1e4), 38)
    b.put(0, 2)                      # quarter cycle indicator
    b.put(round(ecef_m[2] * 1e4), 38)
    return _frame(b)


def msg_msm7(msg: int, epoch_ms: int, n_sats: int, n_sigs: int, rng: np.random.Generator,
             station: int = 7) -> bytes:
    """An MSM7 frame (1077 GPS, 1087 GLONASS, 1097 Galileo) with random but valid content."""
    b = _Bits()
    b.put(msg, 12)
    b.put(station, 12)
    b.put(epoch_ms % (604800 * 1000) if msg != 1087 else epoch_ms % 86_400_000, 30)
    b.put(1, 1)                      # multiple message bit: more MSMs of this epoch follow
    b.put(0, 3)                      # IODS
    b.put(0, 7)                      # reserved
    b.put(0, 2)                      # clock steering
    b.put(0, 2)                      # external clock
    b.put(0, 1)                      # smoothing
    b.put(0, 3)                      # smoothing interval
    sats = sorted(rng.choice(np.arange(1, 33), n_sats, replace=False))
    sigs = [2, 16, 23, 30][:n_sigs]
    b.put(sum(1 << (64 - s) for s in sats), 64)
    b.put(sum(1 << (32 - s) for s in sigs), 32)
    ncell = n_sats * n_sigs
    b.put((1 << ncell) - 1, ncell)   # every satellite on every signal
    for f in (lambda: b.put(int(rng.integers(60, 90)), 8),          # rough range, ms
              lambda: b.put(0, 4),                                   # extended info
              lambda: b.put(int(rng.integers(0, 1024)), 10),         # rough range mod 1 ms
              lambda: b.put(int(rng.integers(-8000, 8000)), 14)):    # rough phase-range rate
        for _ in range(n_sats):
            f()
    for nbits, lo, hi in ((20, -400_000, 400_000), (24, -4_000_000, 4_000_000), (10, 0, 700),
                          (1, 0, 1), (10, 400, 900), (15, -8000, 8000)):
        for _ in range(ncell):
            b.put(int(rng.integers(lo, hi)), nbits)
    return _frame(b)


def epoch_frames(k: int, rng: np.random.Generator) -> list[bytes]:
    """One second of a multi-constellation base station: 1005 + three MSM7 (one > 720 B)."""
    t = 100_000 + 1000 * k
    return [msg_1005(), msg_msm7(1077, t, 10, 2, rng), msg_msm7(1087, t, 7, 2, rng),
            msg_msm7(1097, t, 20, 3, rng)]


class _NmeaCaster(ClientHandler):
    """pygnssutils' handler, with a source table that asks for GGA (STR nmea = 1) and the
    requests recorded."""

    def setup(self, *args, **kwargs):
        self.server.open_sockets.append(self.request)
        super().setup(*args, **kwargs)

    def _process_ntrip_request(self, data: bytes):
        self.server.requests.append(data)
        return super()._process_ntrip_request(data)

    def _format_sourcetable(self) -> str:
        text = super()._format_sourcetable()
        if not self.server.wants_gga:
            return text
        return text.replace(";0;0;PYGNSSUTILS;", ";1;0;PYGNSSUTILS;")


@dataclass
class Caster:
    """A real NTRIP caster on 127.0.0.1:`port` (module doc). `push(frame)` serves it to every
    connected client and records it in `served` (with the wall time) once a client gets it."""

    version: str = "2.0"
    wants_gga: bool = False
    port: int = 0
    served: list[tuple[float, bytes]] = field(default_factory=list)
    requests: list[bytes] = field(default_factory=list)

    def __post_init__(self) -> None:
        if not self.port:
            self.port = free_tcp_port()
        self._server = None
        self._lock = threading.Lock()

    def start(self) -> None:
        self._mq: queue.Queue = queue.Queue()
        srv = SocketServer(None, 1, 5, self._mq, ("127.0.0.1", self.port), _NmeaCaster,
                           ntripversion=self.version, ntripuser=USER, ntrippassword=PASSWORD)
        srv.requests = self.requests
        srv.wants_gga = self.wants_gga
        srv.open_sockets = []
        self._server = srv
        threading.Thread(target=srv.serve_forever, daemon=True).start()

    @property
    def clients(self) -> int:
        return self._server.connections if self._server is not None else 0

    def push(self, frame: bytes, t_unix_s: float) -> None:
        if self._server is None:
            return
        if self.clients > 0:
            self.served.append((t_unix_s, frame))
        self._mq.put(frame)

    def stop(self) -> None:
        """Drop every client and stop listening (a caster going down)."""
        srv, self._server = self._server, None
        if srv is None:
            return
        srv.shutdown()
        for sock in srv.open_sockets:
            with contextlib.suppress(OSError):
                sock.shutdown(socket.SHUT_RDWR)
        for clq in srv.clientqueues:       # wake each handler: its write fails, it ends
            clq["queue"].put(b"\xd3")
        srv.server_close()

    def url(self, user: str = USER, password: str = PASSWORD, **query) -> str:
        q = "&".join(f"{k}={v}" for k, v in query.items())
        return (f"ntrip://{user}:{password}@127.0.0.1:{self.port}/{MOUNT}"
                + (f"?{q}" if q else ""))
