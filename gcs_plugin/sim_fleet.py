"""An in-process simulated fleet (`sim_harness.Fleet`) on its own event loop in a daemon thread.

Used by `dronepaint demo`, `run --sim N` and `replay`: the ground station's loop (MAVSDK, session,
console) and the vehicles' physics then never wait on each other.
"""

from __future__ import annotations

import asyncio
import threading

from gcs_plugin.errors import GcsError


class SimFleetError(GcsError):
    """The in-process simulated fleet did not start; says why."""


class ThreadedFleet:
    """`sim_harness.Fleet` on its own event loop in a daemon thread (context manager)."""

    def __init__(self, **fleet_kwargs) -> None:
        self._kw = fleet_kwargs
        self._ready = threading.Event()
        self._loop: asyncio.AbstractEventLoop | None = None
        self._stop: asyncio.Event | None = None
        self._error: BaseException | None = None
        self.fleet = None
        self._thread = threading.Thread(target=self._main, name="sim-fleet", daemon=True)

    def _main(self) -> None:
        from sim_harness.fleet import Fleet

        async def run() -> None:
            self._stop = asyncio.Event()
            async with Fleet(**self._kw) as fleet:
                self.fleet = fleet
                self._ready.set()
                await self._stop.wait()

        self._loop = asyncio.new_event_loop()
        try:
            self._loop.run_until_complete(run())
        except BaseException as exc:  # reported to the caller's thread in __enter__/__exit__
            self._error = exc
            self._ready.set()
        finally:
            self._loop.close()

    def __enter__(self):
        self._thread.start()
        if not self._ready.wait(30.0):
            raise SimFleetError("simulated fleet did not start within 30 s")
        if self._error is not None:
            raise SimFleetError(f"simulated fleet failed to start: {self._error}") from self._error
        return self.fleet

    def __exit__(self, *exc: object) -> None:
        if self._loop is not None and self._stop is not None and self._loop.is_running():
            self._loop.call_soon_threadsafe(self._stop.set)
        self._thread.join(timeout=15.0)
