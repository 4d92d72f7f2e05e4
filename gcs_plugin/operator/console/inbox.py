"""The console's commands on their way to the live loop, safety buttons first.

One priority queue: a safety button (hold, land, return all) is always taken before any mouse
sample still waiting, whatever their order of arrival, and is never refused. Mouse samples wait
in arrival order, at most `max_pending` of them: beyond that a sample is refused (the page is
told), so a flood of them can neither exhaust memory nor delay a button.
"""

from __future__ import annotations

import asyncio
import itertools

from gcs_plugin.operator.commands import OperatorCommand

URGENT_KINDS = frozenset({"hold_all", "land_all", "return_all"})


class CommandInbox:
    """`put` from the server, `get` in the live loop's console pump (`LiveLoop.pump_console`)."""

    def __init__(self, max_pending: int = 256) -> None:
        if max_pending < 1:
            raise ValueError(f"max_pending must be >= 1, got {max_pending}")
        self.max_pending = max_pending
        self._q: asyncio.PriorityQueue[tuple[int, int, OperatorCommand]] = asyncio.PriorityQueue()
        self._seq = itertools.count()
        self._normal = 0

    def put(self, cmd: OperatorCommand) -> bool:
        """Queue `cmd`; False when it is a non-urgent command and `max_pending` are waiting."""
        urgent = cmd.kind in URGENT_KINDS
        if not urgent:
            if self._normal >= self.max_pending:
                return False
            self._normal += 1
        self._q.put_nowait((0 if urgent else 1, next(self._seq), cmd))
        return True

    async def get(self) -> OperatorCommand:
        prio, _, cmd = await self._q.get()
        if prio:
            self._normal -= 1
        return cmd

    def get_nowait(self) -> OperatorCommand:
        """The next command without waiting (asyncio.QueueEmpty when there is none)."""
        prio, _, cmd = self._q.get_nowait()
        if prio:
            self._normal -= 1
        return cmd

    def qsize(self) -> int:
        return self._q.qsize()

    def empty(self) -> bool:
        return self._q.empty()
