"""The session journal: one JSON object per line, flushed and fsynced per event.

Every event the session produces (commands with pen positions, transitions, refusals, strokes,
confirmed drawings, plans, vehicle results) is appended as one line and forced to disk before
`append` returns, so a crash or a kill loses at most the event being written. A kill in the middle
of a write leaves a last line without its newline (or cut inside the JSON): `read_journal` drops
exactly that line and keeps every complete event before it. A damaged line anywhere else is an
error naming the file and line (the journal is append-only, so that means tampering or a disk
problem, not a crash).

`replay` feeds the journaled commands and live-loop feedback through a fresh `Session` and so
rebuilds the same drawing; `confirmed_drawings` reads the drawings the operator confirmed. An
event that is well-formed JSON but not a valid event of its type (a missing field, a value of the
wrong type or not finite, a command the session would never have journaled, feedback that does not
fit the session's state) is a `MalformedJournal` naming the file and line: bad input, exit 2 for
`dronepaint eval` and `replay` (it is a `UsageError`). `read_journal` returns the events as a
`JournalEvents` list, which remembers the file and each event's line for these messages.

The live loop's supervisor appends `task_restart` / `task_gave_up` events (a task that died and
was restarted, `operator.supervisor`); replay skips them, like any event type it does not use.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

import numpy as np

from gcs_plugin.errors import SessionError, UsageError
from gcs_plugin.operator.commands import (
    ADOPT_ERRORS,
    OperatorCommand,
    command_problem,
    is_finite_number,
    json_number,
)
from gcs_plugin.operator.drawing_json import drawing_from_json
from gcs_plugin.operator.session import Session
from mission.errors import PlanError
from mission.model import Drawing

JOURNAL_VERSION = 1


class JournalError(SessionError):
    """A journal file cannot be read or written; names the file and line."""


class MalformedJournal(JournalError, UsageError):
    """A journal given as input is not a valid journal (bad input: exit 2); names file and line."""


class JournalPathError(JournalError, UsageError):
    """The journal path the user named cannot be used: missing (to read), not permitted, a
    directory, below a file (bad input: exit 2, as for every path the user names; any other I/O
    error stays a JournalError, exit 1)."""


#: the OSErrors that mean the named path cannot be used (as `gcs_plugin.cli.main` maps them)
_BAD_PATH = (FileNotFoundError, PermissionError, IsADirectoryError, NotADirectoryError,
             FileExistsError)


#: what a malformed event raises while it is interpreted (PlanError: a stroke that is no stroke)
EVENT_ERRORS = (*ADOPT_ERRORS, SessionError, PlanError)


class JournalEvents(list):
    """The events of one journal file (a plain list of dicts) that remember where they came from:
    `path` and `lines[i]`, the file line of event i."""

    def __init__(self, events=(), path: Path | None = None, lines: list[int] | None = None):
        super().__init__(events)
        self.path = path
        self.lines = lines if lines is not None else list(range(1, len(self) + 1))

    def where(self, i: int) -> str:
        """"journal FILE: line N" for event i (as far as it is known)."""
        line = self.lines[i] if i < len(self.lines) else i + 1
        return f"journal {self.path or '(events)'}: line {line}"


def _where(events: Iterable[dict], i: int) -> str:
    if isinstance(events, JournalEvents):
        return events.where(i)
    return f"journal event {i + 1}"


def _malformed(events: Iterable[dict], i: int, ev: dict, exc: BaseException) -> MalformedJournal:
    detail = exc.args[0] if isinstance(exc, KeyError) and exc.args else exc
    what = f"missing field {detail!r}" if isinstance(exc, KeyError) else str(exc)
    return MalformedJournal(f"{_where(events, i)}: malformed {str(ev.get('type'))[:40]!r} "
                            f"event: {what}")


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
        except _BAD_PATH as exc:
            raise JournalPathError(f"journal {self.path}: cannot open for append: "
                                   f"{exc.filename}: {exc.strerror or exc}") from exc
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
    except _BAD_PATH as exc:
        raise JournalPathError(f"journal {p}: cannot read: {exc.strerror or exc}") from exc
    except OSError as exc:
        raise JournalError(f"journal {p}: cannot read: {exc}") from exc
    lines = data.split(b"\n")
    # After a clean write the file ends with "\n", so the last split element is empty.
    tail = lines.pop()
    events = JournalEvents(path=p, lines=[])
    truncated = bool(tail.strip())
    for i, raw in enumerate(lines, start=1):
        if not raw.strip():
            continue
        try:
            ev = json.loads(raw)
        except (json.JSONDecodeError, UnicodeDecodeError, RecursionError) as exc:
            raise MalformedJournal(f"journal {p}: line {i} is not valid JSON: "
                                   f"{type(exc).__name__}: {str(exc)[:200]}") from exc
        if not isinstance(ev, dict) or not isinstance(ev.get("type"), str):
            raise MalformedJournal(f"journal {p}: line {i} is not an event object with a "
                                   "'type'")
        events.append(ev)
        events.lines.append(i)
    if truncated:
        # An unterminated last line may still hold a complete event (killed between the JSON
        # and its newline); keep it if it parses.
        try:
            ev = json.loads(tail)
            if isinstance(ev, dict) and isinstance(ev.get("type"), str):
                events.append(ev)
                events.lines.append(len(lines) + 1)
                truncated = False
        except (json.JSONDecodeError, UnicodeDecodeError, RecursionError):
            pass
    return JournalRead(events=events, truncated_tail=truncated)


def session_from_start(events: Iterable[dict], journal: Any = None) -> Session:
    """A fresh Session configured like the journal's `session_start` event."""
    for i, ev in enumerate(events):
        if ev.get("type") == "session_start":
            try:
                return _session_of(ev, journal)
            except EVENT_ERRORS as exc:
                raise _malformed(events, i, ev, exc) from exc
    where = events.path if isinstance(events, JournalEvents) else "(events)"
    raise MalformedJournal(f"journal {where}: no session_start event")


def _session_of(ev: dict, journal: Any) -> Session:
    size = [int(v) for v in ev["image_size_px"]]
    if len(size) != 2:
        raise ValueError(f"image_size_px must be [width, height], got {size}")
    formations = ev["formations"]
    if not isinstance(formations, list) or not all(isinstance(f, str) for f in formations):
        raise ValueError("formations must be a list of names")
    color = [int(c) for c in ev.get("color_rgb", (255, 255, 255))]
    if len(color) != 3 or not all(0 <= c <= 255 for c in color):
        raise ValueError(f"color_rgb must be three values 0..255, got {color}")
    meta = ev.get("meta")
    if meta is not None and not isinstance(meta, dict):
        raise ValueError("meta must be an object")
    radius = float(ev["erase_radius_px"])
    if not np.isfinite(radius):
        raise ValueError(f"erase_radius_px {radius} is not finite")
    return Session((size[0], size[1]), journal=journal, erase_radius_px=radius,
                   min_stroke_points=int(ev["min_stroke_points"]), formations=tuple(formations),
                   color_rgb=(color[0], color[1], color[2]), meta=meta)


def replay(events: list[dict]) -> Session:
    """Rebuild the session by re-applying its commands and feedback in order.

    Returns the session in the state it had at the last journaled event: its `drawing()`, `flown`
    drawings, state and refusals are those of the original run.
    """
    session = session_from_start(events)
    started = False
    for i, ev in enumerate(events):
        t = ev.get("type")
        if t == "session_start":
            if started:
                break  # a second session appended to the same file: replay the first only
            started = True
            continue
        try:
            if t == "command":
                cmd = OperatorCommand.from_json(ev)
                problem = command_problem(cmd)
                if problem is not None:  # the session journals only valid commands
                    raise ValueError(problem)
                session.handle(cmd)
            elif t == "feedback":
                apply_feedback(session, ev)
        except EVENT_ERRORS as exc:
            raise _malformed(events, i, ev, exc) from exc
    return session


def confirmed_drawings(events: Iterable[dict]) -> list[Drawing]:
    """The drawings the operator confirmed, in order, as journaled."""
    out = []
    for i, ev in enumerate(events):
        if ev.get("type") == "confirm":
            try:
                if not isinstance(ev["drawing"], dict):
                    raise ValueError("drawing must be an object")
                out.append(drawing_from_json(ev["drawing"]))
            except EVENT_ERRORS as exc:
                raise _malformed(events, i, ev, exc) from exc
    return out


def session_meta(events: Iterable[dict]) -> dict:
    """The session's `meta` (what the recorder noted: source, canvas, the targets shown); a
    malformed one, or targets that are not placements, is a MalformedJournal."""
    for i, ev in enumerate(events):
        if ev.get("type") == "session_start":
            meta = ev.get("meta") or {}
            try:
                if not isinstance(meta, dict):
                    raise ValueError("meta must be an object")
                _check_targets(meta.get("targets", []))
            except (TypeError, ValueError) as exc:
                raise _malformed(events, i, ev, exc) from None
            return dict(meta)
    return {}


def _check_targets(targets: Any) -> None:
    """meta.targets: a list of {"shape": name, "center_px": [u, v], "size_px": s} (the keys
    optional: a target without a placement is not matched to strokes)."""
    if not isinstance(targets, list):
        raise TypeError("meta.targets must be a list")
    for k, t in enumerate(targets):
        if not isinstance(t, dict):
            raise TypeError(f"meta.targets[{k}] must be an object")
        if "shape" in t and not isinstance(t["shape"], str):
            raise TypeError(f"meta.targets[{k}].shape must be a name")
        c = t.get("center_px", [0.0, 0.0])
        if not (isinstance(c, list) and len(c) == 2
                and all(is_finite_number(v) for v in c)):
            raise ValueError(f"meta.targets[{k}].center_px must be [u, v] (finite numbers)")
        if "size_px" in t and not (is_finite_number(t["size_px"]) and t["size_px"] > 0):
            raise ValueError(f"meta.targets[{k}].size_px must be a number > 0")


FEEDBACK = ("planning_started", "plan_ready", "plan_failed", "vehicle_result", "flight_finished",
            "landed", "takeoff_failed")


def apply_feedback(session: Session, event: dict) -> None:
    """Re-apply a journaled feedback event (used by replay). A malformed one raises KeyError,
    TypeError, ValueError or SessionError."""
    what = event["what"]
    t = json_number(event["t_s"], "t_s")
    if not math.isfinite(t):
        raise ValueError(f"t_s {t} is not finite")
    if what == "flight_finished" and not isinstance(event["ok"], bool):
        raise TypeError("flight_finished 'ok' must be true or false")
    if what == "planning_started":
        session.planning_started(t)
    elif what == "plan_ready":
        session.plan_ready(t, event.get("summary", {}))
    elif what == "plan_failed":
        session.plan_failed(t, event.get("reason", ""))
    elif what == "vehicle_result":
        session.vehicle_result(t, event["vehicle"], event.get("result", {}))
    elif what == "flight_finished":
        session.flight_finished(t, bool(event["ok"]), event.get("detail", ""))
    elif what == "landed":
        session.landed(t)
    elif what == "takeoff_failed":
        session.takeoff_failed(t, event.get("reason", ""))
    else:
        raise SessionError(f"unknown feedback event {what!r} at t={t:.3f}s")
