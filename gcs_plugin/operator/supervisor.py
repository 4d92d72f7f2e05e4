"""Keep long-running tasks alive: a task that dies is recorded and restarted, with back-off.

`Supervisor.spawn(name, factory)` runs `await factory()` as a task. When it ends with an
exception (any `Exception`: a bug as much as a project error), the supervisor

- appends `{"type": "task_restart", "task", "t_s", "error", "where", "attempt", "backoff_s"}` to
  the journal (the session's, `gcs_plugin.operator.journal`) and logs it,
- waits the back-off (`base_backoff_s`, doubling per restart within `window_s`, at most
  `max_backoff_s`) and starts a fresh `factory()`;
- after `max_restarts` restarts within `window_s` it stops trying: `{"type": "task_gave_up",
  ...}` is journaled, the name lands in `gave_up`, and `on_give_up(name, exc)` is called (the
  owner decides: e.g. land the swarm).

A task that returns normally is done (not restarted); cancellation is never swallowed. Restarting
is for tasks whose state lives outside the coroutine (a queue pump, a telemetry consumer): one
that died in the middle of a step must be safe to start again from the top.
"""

from __future__ import annotations

import asyncio
import contextlib
import time
import traceback
from collections.abc import Awaitable, Callable
from dataclasses import dataclass
from typing import Protocol

from gcs_plugin.errors import DRONEPAINT_ERRORS, UsageError


class EventSink(Protocol):
    def append(self, event: dict) -> None: ...


@dataclass(frozen=True)
class RestartPolicy:
    """How often a dead task is restarted: back-off doubling from `base_backoff_s` up to
    `max_backoff_s`; at most `max_restarts` restarts within any `window_s` seconds."""

    base_backoff_s: float = 0.05
    max_backoff_s: float = 5.0
    max_restarts: int = 10
    window_s: float = 60.0

    def __post_init__(self) -> None:
        if not (0 < self.base_backoff_s <= self.max_backoff_s < float("inf")):
            raise UsageError(f"restart back-off must be 0 < base <= max < inf, got "
                             f"{self.base_backoff_s!r}, {self.max_backoff_s!r}")
        if self.max_restarts < 0 or not self.window_s > 0:
            raise UsageError("max_restarts must be >= 0 and window_s > 0")


def _where(exc: BaseException) -> str:
    frames = traceback.extract_tb(exc.__traceback__)
    return f"{frames[-1].filename}:{frames[-1].lineno}" if frames else ""


class Supervisor:
    """Runs named tasks and restarts those that die (see the module docstring).

    journal: where restarts are recorded (None: log only). clock: the `t_s` of the records
    (the session's clock); monotonic: for the restart window (seconds).
    """

    def __init__(self, journal: EventSink | None = None, *,
                 policy: RestartPolicy | None = None,
                 clock: Callable[[], float] = time.monotonic,
                 monotonic: Callable[[], float] = time.monotonic,
                 log: Callable[[str], None] | None = None,
                 on_give_up: Callable[[str, BaseException], None] | None = None) -> None:
        self.journal = journal
        self.policy = policy or RestartPolicy()
        self.clock = clock
        self.monotonic = monotonic
        self.log = log or (lambda _m: None)
        self.on_give_up = on_give_up
        self.tasks: dict[str, asyncio.Task] = {}
        #: every restart and give-up, as journaled
        self.records: list[dict] = []
        self.gave_up: set[str] = set()

    def spawn(self, name: str, factory: Callable[[], Awaitable[None]]) -> asyncio.Task:
        if name in self.tasks and not self.tasks[name].done():
            raise UsageError(f"task {name!r} is already running")
        task = asyncio.create_task(self._keep(name, factory), name=f"supervised:{name}")
        self.tasks[name] = task
        return task

    async def stop(self) -> None:
        """Cancel every task and wait for them."""
        for t in self.tasks.values():
            t.cancel()
        for t in self.tasks.values():
            with contextlib.suppress(asyncio.CancelledError):
                await t
        self.tasks.clear()

    async def _keep(self, name: str, factory: Callable[[], Awaitable[None]]) -> None:
        recent: list[float] = []
        while True:
            try:
                await factory()
                return
            except Exception as exc:
                now = self.monotonic()
                recent = [t for t in recent if now - t < self.policy.window_s]
                if len(recent) >= self.policy.max_restarts:
                    self._record("task_gave_up", name, exc, attempt=len(recent) + 1)
                    self.gave_up.add(name)
                    if self.on_give_up is not None:
                        self.on_give_up(name, exc)
                    return
                recent.append(now)
                backoff = min(self.policy.max_backoff_s,
                              self.policy.base_backoff_s * 2 ** (len(recent) - 1))
                self._record("task_restart", name, exc, attempt=len(recent),
                             backoff_s=round(backoff, 3))
            await asyncio.sleep(backoff)

    def _record(self, kind: str, name: str, exc: BaseException, **fields: object) -> None:
        event = {"type": kind, "task": name, "t_s": float(self.clock()),
                 "error": f"{type(exc).__name__}: {exc}"[:500], "where": _where(exc), **fields}
        self.records.append(event)
        verb = "restarting" if kind == "task_restart" else "gave up on"
        self.log(f"task {name} died ({event['error']} at {event['where']}); {verb} it")
        if self.journal is not None:
            try:
                self.journal.append(event)
            except DRONEPAINT_ERRORS as jexc:  # the journal itself failing must not kill us
                self.log(f"could not journal the {kind} of {name}: {jexc}")
