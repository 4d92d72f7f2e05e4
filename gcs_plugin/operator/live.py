"""The live loop: frames → tracker → classifier → recognizer → session → planner → swarm.

Its parts, each usable alone:

- `operator.perception.Perception`: one hand (or none) per frame → `GestureReading` and
  debounced operator commands.
- `operator.executor.SwarmExecutor`: carries out the session's effects on real vehicle links
  (take off, plan and fly a confirmed drawing, hold / land / return all, live following) and
  reports back to the session; configured by `operator.live_config.LiveConfig`.
- `LiveLoop` (here): feeds commands into the session (from perception and from the console's
  buttons and mouse), runs the effects one after the other in a worker task — hold, land and
  return cancel a flight in progress — and keeps the console model up to date.
"""

from __future__ import annotations

import asyncio
import contextlib
import time

from gcs_plugin.errors import DRONEPAINT_ERRORS
from gcs_plugin.operator.commands import OperatorCommand
from gcs_plugin.operator.console.model import ConsoleModel
from gcs_plugin.operator.effects import Effect, FollowTarget, Hold, Land, ReturnHome
from gcs_plugin.operator.executor import SwarmExecutor
from gcs_plugin.operator.perception import Perception
from gcs_plugin.operator.session import Session
from gcs_plugin.operator.supervisor import RestartPolicy, Supervisor
from gesture.classifier import GestureReading
from gesture.commands import Command
from gesture.hand import HandLandmarks

URGENT = (Hold, Land, ReturnHome)


class LiveLoop:
    """Commands into the session, effects to the executor (one at a time), state to the console.

    Urgent effects (hold, land, return) cancel a painting in progress before they run, and the
    effects still waiting that they supersede (take-off, painting, following, formation) are
    dropped, so nothing queued earlier runs before them. The loop's long-running tasks (the
    effect worker, the console pump) run under a `Supervisor`: one that dies is journaled
    (`task_restart`) and restarted with back-off (`restart_policy`).

    journal: where the supervisor records restarts (default: the session's journal).
    """

    def __init__(self, session: Session, executor: SwarmExecutor,
                 perception: Perception | None = None, model: ConsoleModel | None = None, *,
                 journal=None, restart_policy: RestartPolicy | None = None) -> None:
        self.session = session
        self.executor = executor
        self.perception = perception
        self.model = model
        self._queue: asyncio.Queue[Effect] = asyncio.Queue()
        self._current: asyncio.Task | None = None
        self.busy = asyncio.Event()
        self.idle = asyncio.Event()
        self.idle.set()
        self.errors: list[str] = []
        #: effects dropped because an urgent one superseded them (type names)
        self.superseded: list[str] = []
        self.supervisor = Supervisor(
            session.journal if journal is None else journal, policy=restart_policy,
            clock=getattr(executor, "now", time.monotonic), log=self._log)

    def _log(self, msg: str) -> None:
        log = getattr(self.executor, "log", None)
        if log is not None:
            log(msg)

    def start(self) -> None:
        self.supervisor.spawn("effects", self._work)

    def serve_console(self, inbox) -> None:
        """Pump the console's commands (`inbox`: a `CommandInbox` or asyncio.Queue), supervised."""
        self.supervisor.spawn("console", lambda: self.pump_console(inbox))

    async def stop(self) -> None:
        await self.supervisor.stop()
        if self._current is not None and not self._current.done():
            self._current.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._current

    def frame(self, hand: HandLandmarks | None, t_s: float) -> GestureReading | None:
        """One camera frame's hand (or None) through perception and the session."""
        assert self.perception is not None
        reading, cmds = self.perception.step(hand, t_s)
        if self.model is not None:
            self.model.t_s = t_s
            self.model.set_hand(None if hand is None else hand.landmarks_norm,
                                None if reading is None else reading.gesture,
                                None if reading is None else reading.confidence)
        for c in cmds:
            self.command(c)
        return reading

    def command(self, cmd: Command | OperatorCommand, source: str = "gesture") -> None:
        for eff in self.session.handle(cmd, source):
            if isinstance(eff, FollowTarget):
                self.executor.follow_target(eff)  # live, not queued behind anything
                continue
            if isinstance(eff, URGENT):
                self._supersede()
            self._queue.put_nowait(eff)
            self.idle.clear()

    def _supersede(self) -> None:
        """An urgent effect arrived: cancel the running one, drop waiting non-urgent ones."""
        if self._current is not None and not self._current.done():
            self._current.cancel()
        kept: list[Effect] = []
        while not self._queue.empty():
            eff = self._queue.get_nowait()
            if isinstance(eff, URGENT):
                kept.append(eff)
            else:
                self.superseded.append(type(eff).__name__)
        for eff in kept:
            self._queue.put_nowait(eff)

    async def _work(self) -> None:
        me = asyncio.current_task()
        try:
            while True:
                eff = await self._queue.get()
                self._current = asyncio.create_task(self.executor.execute(eff))
                try:
                    await self._current
                except asyncio.CancelledError:
                    if me is not None and me.cancelling():
                        raise
                except DRONEPAINT_ERRORS as exc:
                    self.errors.append(f"{type(eff).__name__}: {exc}")
                    self.executor.log(f"{type(eff).__name__} failed: {exc}")
                finally:
                    self._current = None
                if self._queue.empty():
                    self.idle.set()
        finally:  # died (the supervisor restarts it) or stopped: nothing runs now
            if self._queue.empty():
                self.idle.set()

    async def wait_idle(self, timeout_s: float) -> None:
        await asyncio.wait_for(self.idle.wait(), timeout_s)

    async def pump_console(self, queue) -> None:
        """Consume the console's commands (buttons, mouse) forever. A command the session
        refuses is journaled by the session; a project error while carrying one out is logged
        and the next command is taken; anything else ends the pump (its supervisor restarts
        it, see `serve_console`)."""
        while True:
            cmd = await queue.get()
            try:
                self.command(cmd, cmd.source)
            except DRONEPAINT_ERRORS as exc:
                self.errors.append(f"console {cmd.kind}: {exc}")
                self._log(f"console command {cmd.kind} failed: {exc}")
