"""RTCM3 correction sources: an NTRIP caster (pygnssutils' client) and a serial base station
(pyserial + pyrtcm), each an async iterator of whole `RtcmFrame`s that reconnects with
back-off for as long as it is iterated.

Both libraries are thread-based; frames are handed to the event loop with
`call_soon_threadsafe`, so nothing blocks it. State for the operator (`status`): connected,
reconnects, the last error (e.g. "401 Unauthorized"), frames and bytes received.

NTRIP (`NtripSource`): pygnssutils' `GNSSNTRIPClient` speaks NTRIP 1 / 2 with Basic
credentials and sends GGA in the request (v2 `Ntrip-GGA` header, v1 after the request) and
every `gga_interval_s`. Its own retry loop has no cap on its delay (interval·2^n) and never
resets, so it runs with `retries=0`: this module restarts it after `Backoff` delays (0.5 s
doubling to 8 s, reset once frames flow), when the client stops (refused, 401, closed) or when
no frame came for `stall_s`. `gga="auto"` asks the caster's source table first and sends GGA
only when the mountpoint's STR "nmea" field is 1.
Serial (`SerialSource`): a u-blox F9P in base mode (or any RTCM3 output) on a serial port,
frames cut and CRC-checked by pyrtcm's `RTCMReader`; a vanished port is reopened with back-off.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import queue
import threading
import time
from collections.abc import AsyncIterator, Callable
from dataclasses import dataclass, field

from gcs_plugin.rtk.backoff import Backoff
from gcs_plugin.rtk.frames import RtcmFrame, message_number
from gcs_plugin.rtk.spec import NtripSpec, SerialSpec
from mission.model import GeoPoint

__all__ = ["NtripSource", "SerialSource", "SourceStatus", "open_source"]

log = logging.getLogger(__name__)


@dataclass
class SourceStatus:
    source: str
    connected: bool = False
    connects: int = 0
    reconnects: int = 0
    last_error: str | None = None
    frames: int = 0
    bytes: int = 0
    gga_sent: bool = False
    events: list[str] = field(default_factory=list)

    def note(self, text: str, clock: Callable[[], float]) -> None:
        self.events.append(f"{clock():.3f} {text}")
        del self.events[:-50]

    def to_json(self) -> dict:
        return {"source": self.source, "connected": self.connected, "connects": self.connects,
                "reconnects": self.reconnects, "last_error": self.last_error,
                "frames": self.frames, "bytes": self.bytes, "gga_sent": self.gga_sent,
                "events": list(self.events)}


class _LoopQueue(queue.Queue):
    """A queue.Queue for pygnssutils' output whose put() lands in an asyncio.Queue."""

    def __init__(self, loop: asyncio.AbstractEventLoop, target: asyncio.Queue) -> None:
        super().__init__()
        self._loop, self._target = loop, target

    def put(self, item, block=True, timeout=None) -> None:
        with contextlib.suppress(RuntimeError):  # loop closed: the run is over
            self._loop.call_soon_threadsafe(self._target.put_nowait, item)


class NtripSource:
    """Frames from an NTRIP caster (module doc)."""

    def __init__(self, spec: NtripSpec, *, gga_position: GeoPoint | None = None,
                 backoff: Backoff | None = None, stall_s: float = 3.0,
                 clock: Callable[[], float] = time.time) -> None:
        self.spec, self.gga_position = spec, gga_position
        self.backoff = backoff or Backoff()
        self.stall_s, self._clock = float(stall_s), clock
        self.status = SourceStatus(spec.describe())

    def _client(self):
        from pygnssutils import GNSSNTRIPClient

        return GNSSNTRIPClient(retries=0, retryinterval=1, timeout=max(1, round(self.stall_s)),
                               verbosity=0)

    def _run_kwargs(self, mountpoint: str, gga: bool, out) -> dict:
        s, p = self.spec, self.gga_position
        kw = {"server": s.host, "port": s.port, "mountpoint": mountpoint, "version": s.version,
              "ntripuser": s.user, "ntrippassword": s.password, "output": out,
              "datatype": "RTCM", "ggainterval": s.gga_interval_s if gga else -1}
        if gga and p is not None:
            kw.update(ggamode=1, reflat=p.lat_deg, reflon=p.lon_deg, refalt=p.alt_amsl_m)
        return kw

    async def wants_gga(self, timeout_s: float = 5.0) -> bool:
        """From the caster's source table: does the mountpoint want our position (STR nmea=1)?
        False when the table says no, has no such mountpoint or cannot be read."""
        if self.spec.gga != "auto":
            return self.spec.gga == "on"
        target: asyncio.Queue = asyncio.Queue()
        client = self._client()
        client.run(**self._run_kwargs("", False, _LoopQueue(asyncio.get_running_loop(), target)))
        deadline = self._clock() + timeout_s
        raw = None
        try:
            while raw is None and self._clock() < deadline:
                try:
                    item, _ = await _get(target, 0.2)
                except TimeoutError:
                    if not client.connected:      # refused, 401, closed: no table
                        self.status.last_error = _status_text(client)
                        return False
                    continue
                raw = item if isinstance(item, list) else None
        finally:
            client.stop()
        if raw is None:
            return False
        for row in raw:
            if row and row[0] == self.spec.mountpoint and len(row) > 10:
                return row[10].strip() == "1"
        return False

    async def frames(self) -> AsyncIterator[RtcmFrame]:
        gga = await self.wants_gga()
        if gga and self.gga_position is None:
            self.status.last_error = "the caster wants GGA but no position is known"
        self.status.gga_sent = gga and self.gga_position is not None
        loop = asyncio.get_running_loop()
        while True:
            target: asyncio.Queue = asyncio.Queue()
            client = self._client()
            self.status.connects += 1
            if self.status.connects > 1:
                self.status.reconnects += 1
            client.run(**self._run_kwargs(self.spec.mountpoint, self.status.gga_sent,
                                          _LoopQueue(loop, target)))
            try:
                async for f in self._drain(client, target):
                    yield f
            finally:
                client.stop()
                self.status.connected = False
            delay = self.backoff.next_delay_s()
            self.status.note(f"disconnected ({self.status.last_error}); retry in {delay:.1f} s",
                             self._clock)
            await asyncio.sleep(delay)

    async def _drain(self, client, target: asyncio.Queue) -> AsyncIterator[RtcmFrame]:
        """Frames from one client until it stops or stalls."""
        last = self._clock()
        while True:
            if not client.connected:
                self.status.last_error = _status_text(client)
                return
            if self._clock() - last > self.stall_s:
                self.status.last_error = f"no frame for {self.stall_s:g} s"
                return
            try:
                raw, _parsed = await _get(target, 0.2)
            except TimeoutError:
                continue
            if not isinstance(raw, bytes | bytearray) or not raw or raw[0] != 0xD3:
                continue   # GGA echoes, source tables
            last = self._clock()
            if not self.status.connected:
                self.status.connected = True
                self.status.note("streaming", self._clock)
            self.backoff.reset()
            self.status.frames += 1
            self.status.bytes += len(raw)
            yield RtcmFrame(last, message_number(raw), bytes(raw))


async def _get(q: asyncio.Queue, timeout_s: float):
    """q.get() with a timeout. Not asyncio.wait_for: on Python 3.11 it can swallow a
    cancellation that races with the item arriving (seen: fly never exited at its end, the
    forwarder kept forwarding); asyncio.timeout tells its own expiry from a cancel."""
    async with asyncio.timeout(timeout_s):
        return await q.get()


def _status_text(client) -> str:
    st = client.status or {}
    if not st:
        return "connection failed"
    if st.get("code") == 200:
        return "stream ended (no data)"
    return f"{st.get('code')} {st.get('description')}"


class _FullReads:
    """A serial port whose read(n) waits for all n bytes (pyrtcm expects whole reads), or
    returns b"" once `stop` is set."""

    def __init__(self, ser, stop: threading.Event) -> None:
        self._ser, self._stop = ser, stop

    def read(self, n: int) -> bytes:
        buf = b""
        while len(buf) < n and not self._stop.is_set():
            buf += self._ser.read(n - len(buf))
        return buf if len(buf) == n else b""


class SerialSource:
    """Frames from a serial base station (module doc)."""

    def __init__(self, spec: SerialSpec, *, backoff: Backoff | None = None,
                 clock: Callable[[], float] = time.time) -> None:
        self.spec, self.backoff, self._clock = spec, backoff or Backoff(), clock
        self.status = SourceStatus(spec.describe())

    def _reader(self, loop, target: asyncio.Queue, stop: threading.Event) -> None:
        import serial
        from pyrtcm import RTCMReader

        post = loop.call_soon_threadsafe
        try:
            with serial.Serial(self.spec.device, self.spec.baud, timeout=0.2) as ser:
                post(target.put_nowait, ("open", None))
                reader = RTCMReader(_FullReads(ser, stop), quitonerror=1)
                while not stop.is_set():
                    raw, _ = reader.read()
                    if raw:
                        post(target.put_nowait, ("frame", (self._clock(), bytes(raw))))
        except (OSError, serial.SerialException) as exc:
            with contextlib.suppress(RuntimeError):
                post(target.put_nowait, ("error", str(exc)))
            return
        with contextlib.suppress(RuntimeError):
            post(target.put_nowait, ("error", "closed"))

    async def frames(self) -> AsyncIterator[RtcmFrame]:
        loop = asyncio.get_running_loop()
        while True:
            target: asyncio.Queue = asyncio.Queue()
            stop = threading.Event()
            self.status.connects += 1
            if self.status.connects > 1:
                self.status.reconnects += 1
            th = threading.Thread(target=self._reader, args=(loop, target, stop), daemon=True,
                                  name=f"rtk-serial {self.spec.device}")
            th.start()
            try:
                while True:
                    kind, value = await target.get()
                    if kind == "open":
                        self.status.connected = True
                        self.status.note("port open", self._clock)
                    elif kind == "frame":
                        t, raw = value
                        self.backoff.reset()
                        self.status.frames += 1
                        self.status.bytes += len(raw)
                        yield RtcmFrame(t, message_number(raw), raw)
                    else:
                        self.status.last_error = value
                        break
            finally:
                stop.set()
                self.status.connected = False
            delay = self.backoff.next_delay_s()
            self.status.note(f"{self.status.last_error}; reopening in {delay:.1f} s",
                             self._clock)
            await asyncio.sleep(delay)


def open_source(spec: NtripSpec | SerialSpec, *, gga_position: GeoPoint | None = None,
                clock: Callable[[], float] = time.time) -> NtripSource | SerialSource:
    if isinstance(spec, NtripSpec):
        return NtripSource(spec, gga_position=gga_position, clock=clock)
    return SerialSource(spec, clock=clock)
