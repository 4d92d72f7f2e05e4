"""An RTK corrections session beside a flight: one source, one forwarder, one task.

    async with RtkSession(spec, links, gga_position=home) as rtk:
        ...                      # frames flow to every connected link meanwhile
        rtk.to_json()            # source state + forwarding stats (fly_summary.json "rtk")

The session starts before the vehicles are connected (frames to links not yet connected are
counted as missed) and ends when the block ends, also on errors and cancellation.
"""

from __future__ import annotations

import asyncio
import contextlib
import time
from collections.abc import Callable, Sequence

from gcs_plugin.rtk.forwarder import RtcmForwarder
from gcs_plugin.rtk.sources import open_source
from gcs_plugin.rtk.spec import NtripSpec, SerialSpec
from mission.model import GeoPoint

__all__ = ["RtkSession"]


class RtkSession:
    def __init__(self, spec: NtripSpec | SerialSpec, links: Sequence, *,
                 gga_position: GeoPoint | None = None, report_every_s: float = 0.0,
                 report: Callable[[str], None] | None = None,
                 clock: Callable[[], float] = time.time) -> None:
        self.spec = spec
        self.source = open_source(spec, gga_position=gga_position, clock=clock)
        self.forwarder = RtcmForwarder(links, clock=clock)
        self._report, self._every = report, report_every_s
        self._tasks: list[asyncio.Task] = []

    async def __aenter__(self) -> RtkSession:
        self._tasks.append(asyncio.create_task(self.forwarder.run(self.source.frames()),
                                               name="rtk-forwarder"))
        if self._report is not None and self._every > 0:
            self._tasks.append(asyncio.create_task(self._reporter(), name="rtk-report"))
        return self

    async def _reporter(self) -> None:
        while True:
            await asyncio.sleep(self._every)
            st = self.source.status
            extra = "" if st.connected else f" (source down: {st.last_error})"
            self._report(self.forwarder.line() + extra)

    async def __aexit__(self, *exc) -> None:
        for t in self._tasks:
            t.cancel()
        for t in self._tasks:
            with contextlib.suppress(asyncio.CancelledError):
                await t
        self._tasks.clear()

    def to_json(self) -> dict:
        return {**self.forwarder.to_json(), "source_status": self.source.status.to_json()}
