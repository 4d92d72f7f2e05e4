"""Bridges MAVSDK 4's native (ctypes) binding into asyncio without worker threads.

`mavsdk.asyncio` wraps every blocking call in `loop.run_in_executor(None, ...)`. The default
executor has `min(32, cpu_count + 4)` threads (6 on this 2-core machine), so 50 vehicles uploading
"concurrently" would really run 6 at a time, and a timed-out call keeps its thread blocked. The
native plugins also offer `*_async(..., callback)` variants that return at once and call back on
MAVSDK's own callback thread; `call_native` turns one of those into an awaitable with a timeout.
Streams (`subscribe_*`) land in a `Broadcast`, which fans each value out to every async consumer.
"""

from __future__ import annotations

import asyncio
import contextlib
from collections.abc import AsyncIterator, Callable
from typing import Any, Generic, TypeVar

T = TypeVar("T")


def _set_if_pending(fut: asyncio.Future, value: Any) -> None:
    if not fut.done():
        fut.set_result(value)


def _post(loop: asyncio.AbstractEventLoop, fn: Callable[..., None], *args: Any) -> None:
    """Schedule fn(*args) on loop from any thread; a closed loop (shutdown) drops it."""
    if loop.is_closed():
        return
    with contextlib.suppress(RuntimeError):  # loop closed between the check and the call
        loop.call_soon_threadsafe(fn, *args)


async def call_native(start: Callable[[Callable[..., None]], Any], timeout_s: float) -> tuple:
    """Run a native `*_async` call: `start(callback)` must issue it with that callback.

    Returns the callback's arguments without the trailing `user_data` (e.g. `(result,)` or
    `(result, data)`). Raises `TimeoutError` after `timeout_s`; a late callback is ignored.
    """
    loop = asyncio.get_running_loop()
    fut: asyncio.Future = loop.create_future()

    def callback(*args: Any) -> None:
        _post(loop, _set_if_pending, fut, args[:-1])

    start(callback)
    return await asyncio.wait_for(fut, timeout_s)


class Broadcast(Generic[T]):
    """Latest value of a stream plus a bounded queue per consumer (oldest dropped when full).

    `publish_threadsafe` may be called from any thread; consumers iterate `stream()`.
    """

    def __init__(self, loop: asyncio.AbstractEventLoop, maxsize: int = 256) -> None:
        self._loop = loop
        self._maxsize = maxsize
        self._queues: set[asyncio.Queue] = set()
        self.latest: T | None = None
        self.updated = asyncio.Event()  # set on every publish; waiters clear it themselves

    def publish_threadsafe(self, value: T) -> None:
        _post(self._loop, self.publish, value)

    def publish(self, value: T) -> None:
        self.latest = value
        self.updated.set()
        for q in self._queues:
            if q.full():
                q.get_nowait()
            q.put_nowait(value)

    async def stream(self, replay_latest: bool = True) -> AsyncIterator[T]:
        q: asyncio.Queue = asyncio.Queue(maxsize=self._maxsize)
        if replay_latest and self.latest is not None:
            q.put_nowait(self.latest)
        self._queues.add(q)
        try:
            while True:
                yield await q.get()
        finally:
            self._queues.discard(q)

    async def wait_for(self, predicate: Callable[[T], bool], timeout_s: float) -> T:
        """Wait until the latest value satisfies predicate; TimeoutError after timeout_s."""

        async def _wait() -> T:
            while True:
                value = self.latest
                if value is not None and predicate(value):
                    return value
                self.updated.clear()
                await self.updated.wait()

        return await asyncio.wait_for(_wait(), timeout_s)


def route_mavsdk_log(min_level: str = "WARN") -> None:
    """Send MAVSDK's own log lines to Python logging (logger "mavsdk") instead of stdout.

    Lines below `min_level` (DEBUG, INFO, WARN, ERROR) are dropped. Process-wide (MAVSDK has one
    log sink); the CLI and benchmarks call it, library code does not.
    """
    import logging

    from mavsdk.logging import LogLevel, log_subscribe

    if getattr(route_mavsdk_log, "subscribed", False):
        return  # MAVSDK keeps every subscriber: subscribing twice would log each line twice
    route_mavsdk_log.subscribed = True  # type: ignore[attr-defined]
    threshold = LogLevel[min_level.upper()]
    logger = logging.getLogger("mavsdk")
    py_level = {LogLevel.DEBUG: logging.DEBUG, LogLevel.INFO: logging.INFO,
                LogLevel.WARN: logging.WARNING, LogLevel.ERROR: logging.ERROR}

    def handler(level, message, file, line) -> bool:
        if level >= threshold:
            logger.log(py_level[level], "%s (%s:%s)", message, file, line)
        return True  # suppress MAVSDK's default printing

    log_subscribe(handler)
