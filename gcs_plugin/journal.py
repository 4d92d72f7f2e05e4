"""The session journal: one JSON object per line, flushed and fsynced per event.

Every event the session produces (commands with pen positions, transitions, refusals, strokes,
confirmed drawings, plans, vehicle results) is appended as one line and forced to disk before
`append` returns, so a crash or a kill loses at most the event being written. A kill in the middle
of a write leaves a last line without its newline (or cut inside the JSON): `read_journal` drops
exactly that line and keeps every complete event before it. A damaged line anywhere else is an
error naming the file and line (the journal is append-only, so that means tampering or a disk
problem, not a crash).

`replay` feeds the journaled commands and live-loop feedback through a fresh `Session` and so
rebuilds the same drawing; `confirmed_drawings` reads the drawings the operator confirmed.
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

import numpy as np

from gcs_plugin.errors import SessionError
from gcs_plugin.session import OperatorCommand, Session, apply_feedback, drawing_from_json
from mission.model import Drawing

JOURNAL_VERSION = 1


class JournalError(SessionError):
    """A journal file cannot be read or written; names the file and line."""


def _jsonable(o: Any) -> Any:
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, tuple | set | frozenset):
        return list(o)
    raise TypeError(f"not JSON-serialisable: {type(o).__name__}")


class Journal:
    """Append-only JSON-lines journal. Use as a context manager or call `close()`.

    path: the file; it is created (with its folder) if missing, appended to otherwise.
    fsync: force each event to disk (default). Tests of throughput may turn it off; a crash
        then can lose what the OS had not written yet.
    """

    def __init__(self, path: str | os.PathLike, *, fsync: bool = True) -> None:
        self.path = Path(path)
        self._fsync = fsync
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._f: IO[str] | None = open(self.path, "a", encoding="utf-8")  # noqa: SIM115
        except OSError as exc:
            raise JournalError(f"journal {self.path}: cannot open for append: {exc}") from exc
        self.count = 0
        if self._f.tell() == 0:
            self.append({"type": "journal", "version": JOURNAL_VERSION})

    def append(self, event: dict) -> None:
        if self._f is None:
            raise JournalError(f"journal {self.path}: append after close")
        try:
            line = json.dumps(event, default=_jsonable, allow_nan=False, separators=(",", ":"))
        except (TypeError, ValueError) as exc:
            raise JournalError(f"journal {self.path}: event {event.get('type')!r} cannot be "
                               f"written as JSON: {exc}") from exc
        # One write call for the whole line: a kill leaves a prefix of it, never a mix.
        self._f.write(line + "\n")
        self._f.flush()
        if self._fsync:
            os.fsync(self._f.fileno())
        self.count += 1

    def close(self) -> None:
        if self._f is not None:
            self._f.close()
            self._f = None

    def __enter__(self) -> Journal:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


@dataclass(frozen=True)
class JournalRead:
    events: list[dict]
    truncated_tail: bool
    """True when the last line was incomplete (a write cut by a crash) and was dropped."""


def read_journal(path: str | os.PathLike) -> JournalRead:
    p = Path(path)
    try:
        data = p.read_bytes()
    except OSError as exc:
        raise JournalError(f"journal {p}: cannot read: {exc}") from exc
    lines = data.split(b"\n")
    # After a clean write the file ends with "\n", so the last split element is empty.
    tail = lines.pop()
    events: list[dict] = []
    truncated = bool(tail.strip())
    for i, raw in enumerate(lines, start=1):
        if not raw.strip():
            continue
        try:
            ev = json.loads(raw)
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise JournalError(f"journal {p}: line {i} is not valid JSON: {exc}") from exc
        if not isinstance(ev, dict) or "type" not in ev:
            raise JournalError(f"journal {p}: line {i} is not an event object with a 'type'")
        events.append(ev)
    if truncated:
        # An unterminated last line may still hold a complete event (killed between the JSON
        # and its newline); keep it if it parses.
        try:
            ev = json.loads(tail)
            if isinstance(ev, dict) and "type" in ev:
                events.append(ev)
                truncated = False
        except (json.JSONDecodeError, UnicodeDecodeError):
            pass
    return JournalRead(events=events, truncated_tail=truncated)


def session_from_start(events: Iterable[dict], journal: Any = None) -> Session:
    """A fresh Session configured like the journal's `session_start` event."""
    for ev in events:
        if ev.get("type") == "session_start":
            return Session(tuple(ev["image_size_px"]), journal=journal,  # type: ignore[arg-type]
                           erase_radius_px=float(ev["erase_radius_px"]),
                           min_stroke_points=int(ev["min_stroke_points"]),
                           formations=tuple(ev["formations"]),
                           color_rgb=tuple(ev.get("color_rgb", (255, 255, 255))),  # type: ignore[arg-type]
                           meta=ev.get("meta"))
    raise JournalError("journal has no session_start event")


def replay(events: list[dict]) -> Session:
    """Rebuild the session by re-applying its commands and feedback in order.

    Returns the session in the state it had at the last journaled event: its `drawing()`, `flown`
    drawings, state and refusals are those of the original run.
    """
    session = session_from_start(events)
    started = False
    for ev in events:
        t = ev.get("type")
        if t == "session_start":
            if started:
                break  # a second session appended to the same file: replay the first only
            started = True
        elif t == "command":
            session.handle(OperatorCommand.from_json(ev))
        elif t == "feedback":
            apply_feedback(session, ev)
    return session


def confirmed_drawings(events: Iterable[dict]) -> list[Drawing]:
    """The drawings the operator confirmed, in order, as journaled."""
    return [drawing_from_json(ev["drawing"]) for ev in events if ev.get("type") == "confirm"]


def session_meta(events: Iterable[dict]) -> dict:
    for ev in events:
        if ev.get("type") == "session_start":
            return dict(ev.get("meta") or {})
    return {}
