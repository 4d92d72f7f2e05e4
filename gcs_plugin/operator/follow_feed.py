"""The executor's live following: at most one `LiveFollower` at a time, fed the pen's canvas
points as they come (`put`, never queued behind an effect) and ended by a None on its source."""

from __future__ import annotations

import asyncio
from collections.abc import AsyncIterator, Callable

from gcs_plugin.errors import DRONEPAINT_ERRORS
from gcs_plugin.operator.following import CanvasPoint, LiveFollower


class FollowFeed:
    """One follower's source queue and task; `log` says how a follower ended badly."""

    def __init__(self, log: Callable[[str], None]) -> None:
        self._log = log
        self._queue: asyncio.Queue[CanvasPoint | None] | None = None
        self._task: asyncio.Task | None = None

    @property
    def active(self) -> bool:
        return self._queue is not None

    def start(self, follower: LiveFollower) -> None:
        """Run `follower` on this feed (`stop` the previous one first)."""
        q: asyncio.Queue[CanvasPoint | None] = asyncio.Queue()
        self._queue = q

        async def source() -> AsyncIterator[CanvasPoint | None]:
            while True:
                item = await q.get()
                yield item
                if item is None:
                    return

        self._task = asyncio.create_task(follower.run(source()))

    def put(self, point: CanvasPoint) -> None:
        """The pen's latest point; ignored when nothing follows."""
        if self._queue is not None:
            self._queue.put_nowait(point)

    async def stop(self) -> None:
        """End the follower (its source ends; it holds every vehicle) and wait for it."""
        if self._task is None:
            return
        assert self._queue is not None
        self._queue.put_nowait(None)
        try:
            await asyncio.wait_for(self._task, 10.0)
        except (TimeoutError, *DRONEPAINT_ERRORS) as exc:
            self._log(f"live following ended: {exc}")
        self._task = self._queue = None
