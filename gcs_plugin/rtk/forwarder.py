"""Every RTCM3 frame to every vehicle, on the links the swarm already holds.

A frame goes out as MAVLink GPS_RTCM_DATA through MAVSDK's rtk plugin
(`PX4Link.send_rtcm`: ≤ 4 fragments of 180 bytes per call, flags = fragmented bit, fragment id,
one 5-bit sequence id per message — the MAVLink definition; PX4's `mavlink_receiver` hands each
fragment in order to its GPS driver). GPS_RTCM_DATA has no target system: MAVSDK sends it on
every connection of the Mavsdk instance, so links sharing one instance (a `MavsdkPool`) are
served by one send through any connected member, and every vehicle still gets each frame once.

Stats per vehicle (`to_json`): frames and bytes sent, bytes/s over the last `window_s`, the
last send time, send errors; and overall frames/s, bytes/s and the frame types seen. A link
not (yet) connected gets nothing and counts the frames it missed.
"""

from __future__ import annotations

import collections
import time
from collections.abc import AsyncIterator, Callable, Sequence
from dataclasses import dataclass, field

from gcs_plugin.errors import DRONEPAINT_ERRORS
from gcs_plugin.rtk.frames import RtcmFrame

__all__ = ["RtcmForwarder"]


@dataclass
class _LinkStats:
    frames: int = 0
    bytes: int = 0
    missed: int = 0
    errors: int = 0
    last_error: str | None = None
    last_unix_s: float | None = None


@dataclass
class _Rate:
    window_s: float
    samples: collections.deque = field(default_factory=collections.deque)

    def add(self, t: float, n: int) -> None:
        self.samples.append((t, n))

    def per_s(self, now: float) -> tuple[float, float]:
        """(frames/s, bytes/s) over the window."""
        while self.samples and now - self.samples[0][0] > self.window_s:
            self.samples.popleft()
        n = len(self.samples)
        return n / self.window_s, sum(b for _, b in self.samples) / self.window_s


class RtcmForwarder:
    """Sends frames to `links` (anything with `send_rtcm(bytes)`, `is_connected`, `name`)."""

    def __init__(self, links: Sequence, *, window_s: float = 5.0,
                 clock: Callable[[], float] = time.time) -> None:
        self.links = list(links)
        self._clock = clock
        # by link identity: a link's name becomes final only once it is connected
        self._stats = {id(x): _LinkStats() for x in self.links}
        self.rate = _Rate(window_s)
        self.types: collections.Counter[int] = collections.Counter()
        self.frames = 0
        self.first_unix_s: float | None = None

    def _groups(self) -> list[list]:
        by_instance: dict[int, list] = {}
        for x in self.links:
            key = id(getattr(x, "mavsdk_instance", None) or x)
            by_instance.setdefault(key, []).append(x)
        return list(by_instance.values())

    def send(self, frame: RtcmFrame) -> None:
        """One frame to every vehicle (module doc)."""
        now = self._clock()
        self.frames += 1
        self.first_unix_s = self.first_unix_s or now
        self.types[frame.msg_type] += 1
        self.rate.add(now, len(frame.raw))
        for group in self._groups():
            up = [x for x in group if getattr(x, "is_connected", False)]
            for x in group:
                if x not in up:
                    self._stats[id(x)].missed += 1
            if not up:
                continue
            try:
                up[0].send_rtcm(frame.raw)
            except DRONEPAINT_ERRORS as exc:
                for x in up:
                    st = self._stats[id(x)]
                    st.errors += 1
                    st.last_error = str(exc)
                continue
            for x in up:
                st = self._stats[id(x)]
                st.frames += 1
                st.bytes += len(frame.raw)
                st.last_unix_s = now

    def stats(self, link) -> _LinkStats:
        return self._stats[id(link)]

    async def run(self, frames: AsyncIterator[RtcmFrame]) -> None:
        """Forward until the source ends or the task is cancelled."""
        async for f in frames:
            self.send(f)

    def to_json(self) -> dict:
        fps, bps = self.rate.per_s(self._clock())
        elapsed = (self._clock() - self.first_unix_s) if self.first_unix_s else 0.0
        return {
            "frames": self.frames, "frames_per_s": round(fps, 2), "bytes_per_s": round(bps, 1),
            "elapsed_s": round(elapsed, 1),
            "message_types": {str(k): v for k, v in sorted(self.types.items())},
            "vehicles": {n: {"frames": s.frames, "bytes": s.bytes, "missed": s.missed,
                             "errors": s.errors, "last_error": s.last_error,
                             "bytes_per_s_avg": round(s.bytes / elapsed, 1) if elapsed else None}
                         for n, s in ((x.name, self._stats[id(x)]) for x in self.links)},
        }

    def line(self) -> str:
        """One status line for the console."""
        fps, bps = self.rate.per_s(self._clock())
        up = sum(1 for x in self.links if getattr(x, "is_connected", False))
        return (f"RTK: {fps:.1f} frames/s, {bps:.0f} B/s to each of {up}/{len(self.links)} "
                f"vehicles, {self.frames} frames")
