"""Progress bars on stderr for the stages of a long `dronepaint plan` (rich).

`StageProgress` is a context manager and the `(stage, done, total)` callback the planner calls
(`mission.show_plan.Progress`): one bar per stage, created the first time the stage reports.
stdout stays the plan's report; on a terminal the bars animate, elsewhere rich prints them once
at the end.
"""

from __future__ import annotations

import time

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn


class StageProgress:
    def __init__(self, console: Console | None = None, clock=time.monotonic) -> None:
        self._progress = Progress(TextColumn("{task.description:<14}"), BarColumn(),
                                  MofNCompleteColumn(), TimeElapsedColumn(),
                                  console=console or Console(stderr=True), get_time=clock)
        self._tasks: dict[str, int] = {}

    def __enter__(self) -> StageProgress:
        self._progress.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._progress.stop()

    def __call__(self, stage: str, done: int, total: int) -> None:
        task = self._tasks.get(stage)
        if task is None:
            task = self._tasks[stage] = self._progress.add_task(stage, total=max(total, 1))
        self._progress.update(task, completed=done, total=max(total, 1))
