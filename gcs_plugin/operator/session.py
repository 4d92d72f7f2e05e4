"""The operator session: what the operator has drawn and where the show stands.

A plain, synchronous state machine (no I/O except the optional journal, no asyncio): it consumes
operator commands — from the gesture recognizer, the console's mouse, or the console's buttons —
and returns *effects* (take off, plan and fly this drawing, land, follow this point, ...) that the
live loop (`operator.live`) carries out against the swarm. The live loop reports back with the
feedback methods (`planning_started`, `plan_ready`, `plan_failed`, `flight_finished`, `landed`).
Keeping the session free of I/O makes every transition testable without vehicles.

States and transitions (command or feedback → new state)::

    idle, landed      takeoff → airborne
    airborne          draw → drawing; erase → erasing; toggle_follow → following
    drawing, erasing  draw → drawing; erase → erasing; confirm (strokes drawn) → confirmed
    confirmed         planning_started → planning
    planning          plan_ready → flying; plan_failed → drawing (strokes kept)
    flying            flight_finished → drawing (canvas cleared; failed: strokes kept)
    following         toggle_follow → airborne; draw → FollowTarget effects; hand_lost → Hold
    any airborne      land / land_all / return_all → landing; hold_all → airborne (show paused)
    landing           landed → landed

The recognizer opens a stroke with "draw" or "erase" and then sends "pen" samples until
"pen_up": a "pen" sample draws or erases according to the command that opened the stroke.

A command that is not valid in the current state is *refused*: nothing changes, a `Refusal` with
a reason for the operator is recorded (`last_refusal`) and journaled. Pen samples refused for the
same reason in a row are journaled once (a held pen sends 30 of them per second).

A command that is not a valid command at all (an unknown kind, a time or pen position that is not
a finite number, a pen command without a pen, fields of the wrong type) is refused the same way,
with kind "invalid" when its kind cannot be shown: `handle` never raises for what it is given, so
one bad message from the console or a recognizer cannot stop the loop that feeds the session
(`command_problem` says what is wrong with a command; replay uses it to reject a bad journal).

Frames: pen positions are image pixels (u right, v down), depth is the hand's distance from the
camera in metres (None when unknown, e.g. mouse input).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from enum import StrEnum
from typing import Any, Protocol

import numpy as np

from gcs_plugin.errors import SessionError
from mission.model import DEFAULT_COLOR_RGB, RGB, Drawing, Stroke


class SessionState(StrEnum):
    IDLE = "idle"
    AIRBORNE = "airborne"
    DRAWING = "drawing"
    ERASING = "erasing"
    CONFIRMED = "confirmed"
    PLANNING = "planning"
    FLYING = "flying"
    FOLLOWING = "following"
    LANDING = "landing"
    LANDED = "landed"


ON_GROUND = frozenset({SessionState.IDLE, SessionState.LANDED})
AIRBORNE_STATES = frozenset(set(SessionState) - ON_GROUND)
EDITABLE = frozenset({SessionState.AIRBORNE, SessionState.DRAWING, SessionState.ERASING})

# Command kinds the session understands (the recognizer's kinds, plus the console's buttons).
PEN_KINDS = frozenset({"draw", "pen"})
COMMAND_KINDS = frozenset({
    "takeoff", "draw", "pen", "pen_up", "erase", "confirm", "land", "next_formation",
    "toggle_follow", "hand_lost", "hold_all", "land_all", "return_all",
})
#: what adopting a duck-typed command can raise (attributes missing or of the wrong type)
ADOPT_ERRORS = (AttributeError, TypeError, ValueError, IndexError, KeyError, OverflowError)


def _is_real(x: Any) -> bool:
    return isinstance(x, int | float | np.integer | np.floating) and not isinstance(x, bool)


def _number(x: Any, name: str) -> float:
    """A JSON number as float; TypeError for anything else (strings, booleans, null)."""
    if not _is_real(x):
        raise TypeError(f"{name} must be a number, got {type(x).__name__} {str(x)[:40]!r}")
    return float(x)


def _finite(x: Any) -> bool:
    try:
        return _is_real(x) and math.isfinite(x)
    except OverflowError:  # an int too large for a float
        return False


@dataclass(frozen=True)
class OperatorCommand:
    """One operator command. `pen_px` (u, v) pixels; `depth_m` hand distance or None.

    `source` says where it came from: "gesture", "mouse" or "button".
    """

    kind: str
    t_s: float
    pen_px: tuple[float, float] | None = None
    depth_m: float | None = None
    gesture: str | None = None
    confidence: float | None = None
    source: str = "gesture"

    @classmethod
    def from_any(cls, cmd: Any, source: str = "gesture") -> OperatorCommand:
        """Adopt a recognizer `Command` (anything with kind, t_s, pen_px, depth_m, ...)."""
        if isinstance(cmd, OperatorCommand):
            return cmd
        pen = getattr(cmd, "pen_px", None)
        depth = getattr(cmd, "depth_m", None)
        conf = getattr(cmd, "confidence", None)
        return cls(
            kind=str(getattr(cmd, "kind")),  # noqa: B009 - duck typing, fail loudly if absent
            t_s=float(getattr(cmd, "t_s")),  # noqa: B009
            pen_px=None if pen is None else (float(pen[0]), float(pen[1])),
            depth_m=None if depth is None else float(depth),
            gesture=getattr(cmd, "gesture", None),
            confidence=None if conf is None else float(conf),
            source=source,
        )

    def to_json(self) -> dict:
        return {
            "kind": self.kind, "t_s": self.t_s,
            "pen_px": None if self.pen_px is None else list(self.pen_px),
            "depth_m": self.depth_m, "gesture": self.gesture, "confidence": self.confidence,
            "source": self.source,
        }

    @classmethod
    def from_json(cls, d: dict) -> OperatorCommand:
        """A journaled command; numbers must be JSON numbers (KeyError/TypeError/ValueError
        otherwise). Whether it is a valid command is `command_problem`'s question."""
        pen = d.get("pen_px")
        if pen is not None and (not isinstance(pen, list) or len(pen) != 2):
            raise ValueError(f"pen_px must be [u, v], got {str(pen)[:60]}")
        return cls(kind=d["kind"], t_s=_number(d["t_s"], "t_s"),
                   pen_px=None if pen is None else (_number(pen[0], "u"), _number(pen[1], "v")),
                   depth_m=d.get("depth_m"), gesture=d.get("gesture"),
                   confidence=d.get("confidence"), source=d.get("source", "gesture"))


def command_problem(c: OperatorCommand) -> str | None:
    """What makes `c` not a valid command (None: valid). Checks types, finiteness and kinds;
    whether the command suits the session's state is `Session.handle`'s business."""
    if not isinstance(c.kind, str) or c.kind not in COMMAND_KINDS:
        return f"unknown command kind {str(c.kind)[:40]!r}"
    if not _finite(c.t_s):
        return f"command {c.kind!r}: t_s {str(c.t_s)[:40]} is not a finite number"
    if c.pen_px is None:
        if c.kind in PEN_KINDS | {"erase"}:
            return f"command {c.kind!r} at t={c.t_s:.3f}s has no pen position"
    elif not (isinstance(c.pen_px, tuple) and len(c.pen_px) == 2
              and all(_finite(x) for x in c.pen_px)):
        return f"command {c.kind!r} at t={c.t_s:.3f}s: pen {str(c.pen_px)[:60]} is not two " \
               "finite numbers"
    for name in ("depth_m", "confidence"):
        x = getattr(c, name)
        if x is not None and not _finite(x):
            return f"command {c.kind!r} at t={c.t_s:.3f}s: {name} {str(x)[:40]} is not finite"
    if c.gesture is not None and not isinstance(c.gesture, str):
        return f"command {c.kind!r}: gesture must be a name, got {type(c.gesture).__name__}"
    if not isinstance(c.source, str):
        return f"command {c.kind!r}: source must be a name, got {type(c.source).__name__}"
    return None


@dataclass(frozen=True)
class Refusal:
    """A command the session did not accept, and why (shown to the operator)."""

    t_s: float
    kind: str
    state: SessionState
    reason: str


# ---- effects: what the live loop must do -------------------------------------------------------

@dataclass(frozen=True)
class TakeOff:
    pass


@dataclass(frozen=True)
class PlanAndFly:
    """Plan `drawing` (mission pipeline + deconfliction) and fly it with `formation`."""

    drawing: Drawing
    formation: str


@dataclass(frozen=True)
class Land:
    pass


@dataclass(frozen=True)
class ReturnHome:
    pass


@dataclass(frozen=True)
class Hold:
    pass


@dataclass(frozen=True)
class StartFollow:
    formation: str


@dataclass(frozen=True)
class FollowTarget:
    """Move the followed point to the pen: pixels, with the hand's depth (m) if known."""

    t_s: float
    pen_px: tuple[float, float]
    depth_m: float | None


@dataclass(frozen=True)
class StopFollow:
    pass


@dataclass(frozen=True)
class FormationChanged:
    formation: str


Effect = TakeOff | PlanAndFly | Land | ReturnHome | Hold | StartFollow | FollowTarget | StopFollow \
    | FormationChanged


class EventSink(Protocol):
    """Where the session journals its events (see `gcs_plugin.operator.journal.Journal`)."""

    def append(self, event: dict) -> None: ...


@dataclass
class _StrokeBuffer:
    t_s: list[float] = field(default_factory=list)
    points_px: list[tuple[float, float]] = field(default_factory=list)
    depth_m: list[float | None] = field(default_factory=list)

    def to_stroke(self, color_rgb: RGB) -> Stroke:
        depth = None
        if self.depth_m and all(d is not None for d in self.depth_m):
            depth = np.asarray(self.depth_m, dtype=float)
        return Stroke(t_s=np.asarray(self.t_s, dtype=float),
                      points_px=np.asarray(self.points_px, dtype=float).reshape(-1, 2),
                      depth_m=depth, color_rgb=color_rgb)


def drawing_to_json(drawing: Drawing) -> dict:
    """The project's drawing JSON: image size, strokes with t_s, points, depth and colour."""
    strokes = []
    for s in drawing.strokes:
        d: dict = {"t_s": s.t_s.tolist(), "points_px": s.points_px.tolist(),
                   "color_rgb": list(s.color_rgb)}
        if s.depth_m is not None:
            d["depth_m"] = s.depth_m.tolist()
        strokes.append(d)
    return {"image_size_px": list(drawing.image_size_px), "strokes": strokes}


def drawing_from_json(d: dict) -> Drawing:
    try:
        size = tuple(int(v) for v in d["image_size_px"])
        strokes = tuple(
            Stroke(t_s=np.asarray(s["t_s"], dtype=float),
                   points_px=np.asarray(s["points_px"], dtype=float).reshape(-1, 2),
                   depth_m=None if s.get("depth_m") is None else np.asarray(s["depth_m"], float),
                   color_rgb=tuple(s.get("color_rgb", DEFAULT_COLOR_RGB)))
            for s in d["strokes"])
    except (KeyError, TypeError, ValueError) as exc:
        raise SessionError(f"malformed drawing record: {exc!r}") from exc
    return Drawing(image_size_px=size, strokes=strokes)  # type: ignore[arg-type]


class Session:
    """The operator session state machine. See the module docstring for the transitions.

    image_size_px: (width, height) of the camera image the pen positions refer to.
    journal: optional event sink; every command, transition, refusal, stroke, plan and vehicle
        result is appended to it.
    erase_radius_px: the eraser removes stroke points within this distance of the fingertip.
    min_stroke_points: shorter strokes (a tap of the pen) are discarded at pen-up.
    formations: names cycled by "next_formation"; the first is the initial one.
    wall_clock: injected clock for the journal's `wall_unix_s` stamps (None: no stamp).
    """

    def __init__(
        self,
        image_size_px: tuple[int, int],
        *,
        journal: EventSink | None = None,
        erase_radius_px: float = 25.0,
        min_stroke_points: int = 2,
        formations: tuple[str, ...] = ("line", "grid", "circle", "v"),
        color_rgb: RGB = DEFAULT_COLOR_RGB,
        wall_clock: Callable[[], float] | None = None,
        meta: dict | None = None,
    ) -> None:
        w, h = image_size_px
        if w <= 0 or h <= 0:
            raise SessionError(f"image size must be positive, got {image_size_px}")
        if erase_radius_px <= 0:
            raise SessionError(f"erase_radius_px must be > 0, got {erase_radius_px}")
        if not formations:
            raise SessionError("at least one formation name is needed")
        self.image_size_px = (int(w), int(h))
        self.erase_radius_px = float(erase_radius_px)
        self.min_stroke_points = int(min_stroke_points)
        self.formations = tuple(formations)
        self.color_rgb = color_rgb
        self._journal = journal
        self._wall_clock = wall_clock
        self.state = SessionState.IDLE
        self.formation_index = 0
        self.strokes: list[Stroke] = []
        self._pen: _StrokeBuffer | None = None
        self._pen_mode: str | None = None  # what "pen" samples do: "draw", "erase" or None
        self.last_refusal: Refusal | None = None
        self.last_command: OperatorCommand | None = None
        self.flown: list[Drawing] = []
        self.pending: Drawing | None = None
        self.last_plan: dict | None = None
        self.vehicle_results: dict[str, dict] = {}
        self._last_refusal_key: tuple[str, str] | None = None
        self._log("session_start", t_s=0.0, image_size_px=list(self.image_size_px),
                  erase_radius_px=self.erase_radius_px, min_stroke_points=self.min_stroke_points,
                  formations=list(self.formations), color_rgb=list(color_rgb), meta=meta or {})

    # ---- queries ---------------------------------------------------------------------------

    @property
    def journal(self) -> EventSink | None:
        """Where this session journals (the live loop records its own events there too)."""
        return self._journal

    @property
    def formation(self) -> str:
        return self.formations[self.formation_index]

    @property
    def pen_down(self) -> bool:
        return self._pen is not None

    def drawing(self, include_open_stroke: bool = False) -> Drawing:
        """The strokes drawn (and not erased) since the last flight."""
        strokes = list(self.strokes)
        if include_open_stroke and self._pen is not None and len(self._pen.t_s) >= 1:
            strokes.append(self._pen.to_stroke(self.color_rgb))
        return Drawing(image_size_px=self.image_size_px, strokes=tuple(strokes))

    def snapshot(self) -> dict:
        """A JSON-able view for the console."""
        r = self.last_refusal
        return {
            "state": str(self.state),
            "formation": self.formation,
            "pen_down": self.pen_down,
            "n_strokes": len(self.strokes),
            "last_refusal": None if r is None else
            {"t_s": r.t_s, "kind": r.kind, "state": str(r.state), "reason": r.reason},
            "last_command": None if self.last_command is None else self.last_command.to_json(),
        }

    # ---- commands --------------------------------------------------------------------------

    def handle(self, cmd: Any, source: str = "gesture") -> list[Effect]:
        """Apply one operator command; returns the effects to carry out (empty when refused).

        Never raises for a malformed command: it is refused (`last_refusal`, journaled) with the
        reason (`command_problem`)."""
        try:
            c = OperatorCommand.from_any(cmd, source)
        except ADOPT_ERRORS as exc:
            return self._refuse_invalid(cmd, f"not a command: {type(exc).__name__}: {exc}")
        problem = command_problem(c)
        if problem is not None:
            return self._refuse_invalid(c, problem)
        self.last_command = c
        # Pen samples are the bulk of the stream: journal them compactly but completely, since
        # replay rebuilds the drawing from them.
        self._log("command", **c.to_json())
        handler = getattr(self, f"_on_{c.kind}")
        return handler(c)

    def _refuse_invalid(self, cmd: Any, reason: str) -> list[Effect]:
        """Refuse what is not a valid command; the refusal carries only JSON-safe values."""
        kind = getattr(cmd, "kind", None)
        shown = kind if isinstance(kind, str) and kind in COMMAND_KINDS else "invalid"
        t = getattr(cmd, "t_s", None)
        t_s = float(t) if _is_real(t) and math.isfinite(t) else 0.0
        return self._refuse(OperatorCommand(shown, t_s), f"invalid command: {reason[:200]}")

    def _refuse(self, c: OperatorCommand, reason: str) -> list[Effect]:
        self.last_refusal = Refusal(c.t_s, c.kind, self.state, reason)
        key = (c.kind, reason)
        if key != self._last_refusal_key:
            self._log("refusal", t_s=c.t_s, kind=c.kind, state=str(self.state), reason=reason)
        self._last_refusal_key = key
        return []

    def _go(self, new: SessionState, t_s: float, why: str) -> None:
        if new is not self.state:
            self._log("transition", t_s=t_s, from_state=str(self.state), to_state=str(new),
                      why=why)
            self.state = new
        self._last_refusal_key = None

    def _on_takeoff(self, c: OperatorCommand) -> list[Effect]:
        if self.state not in ON_GROUND:
            return self._refuse(c, f"cannot take off: the swarm is already {self.state}")
        self._go(SessionState.AIRBORNE, c.t_s, "takeoff")
        return [TakeOff()]

    def _on_pen(self, c: OperatorCommand) -> list[Effect]:
        """A stroke sample: it draws or erases, whichever the last "draw"/"erase" opened."""
        if self._pen_mode == "erase" and self.state is not SessionState.FOLLOWING:
            return self._on_erase(c)
        return self._on_draw(c)

    def _on_draw(self, c: OperatorCommand) -> list[Effect]:
        assert c.pen_px is not None
        self._pen_mode = "draw"
        if self.state is SessionState.FOLLOWING:
            return [FollowTarget(c.t_s, c.pen_px, c.depth_m)]
        if self.state in ON_GROUND:
            return self._refuse(c, "cannot draw: take off first (thumbs up)")
        if self.state not in EDITABLE:
            return self._refuse(c, f"cannot draw while {self.state}: wait for the swarm")
        w, h = self.image_size_px
        u, v = c.pen_px
        if not (0 <= u <= w and 0 <= v <= h):
            return self._refuse(c, f"pen at ({u:.0f}, {v:.0f}) px is outside the {w}x{h} image")
        if self._pen is None:
            self._pen = _StrokeBuffer()
            self._log("pen_down", t_s=c.t_s)
        buf = self._pen
        if buf.t_s and c.t_s < buf.t_s[-1]:
            return self._refuse(c, f"pen sample at t={c.t_s:.3f}s is older than the last one")
        buf.t_s.append(c.t_s)
        buf.points_px.append((float(u), float(v)))
        buf.depth_m.append(c.depth_m)
        self._go(SessionState.DRAWING, c.t_s, "pen")
        return []

    def _end_stroke(self, t_s: float, why: str) -> None:
        buf, self._pen = self._pen, None
        if buf is None:
            return
        if len(buf.t_s) < self.min_stroke_points:
            self._log("stroke_discarded", t_s=t_s, points=len(buf.t_s), why=why)
            return
        stroke = buf.to_stroke(self.color_rgb)
        self.strokes.append(stroke)
        self._log("stroke", t_s=t_s, index=len(self.strokes) - 1, why=why,
                  t0_s=float(stroke.t_s[0]), t1_s=float(stroke.t_s[-1]), points=len(stroke))

    def _on_pen_up(self, c: OperatorCommand) -> list[Effect]:
        self._pen_mode = None
        if self._pen is None:
            return []  # pen already up: "five" held is the resting pose, nothing to refuse
        self._end_stroke(c.t_s, "pen_up")
        return []

    def _on_erase(self, c: OperatorCommand) -> list[Effect]:
        assert c.pen_px is not None
        self._pen_mode = "erase"
        if self.state in ON_GROUND:
            return self._refuse(c, "cannot erase: take off first")
        if self.state not in EDITABLE:
            return self._refuse(c, f"cannot erase while {self.state}")
        self._end_stroke(c.t_s, "erase")
        removed = self._erase_at(np.asarray(c.pen_px, dtype=float))
        if removed:
            self._log("erase", t_s=c.t_s, at_px=list(c.pen_px), points_removed=removed,
                      strokes=len(self.strokes))
        self._go(SessionState.ERASING, c.t_s, "erase")
        return []

    def _erase_at(self, at_px: np.ndarray) -> int:
        """Remove stroke points within the eraser radius; strokes split where points vanish."""
        kept: list[Stroke] = []
        removed = 0
        for s in self.strokes:
            gone = np.linalg.norm(s.points_px - at_px, axis=1) <= self.erase_radius_px
            if not gone.any():
                kept.append(s)
                continue
            removed += int(gone.sum())
            # runs of kept points become strokes of their own
            idx = np.flatnonzero(~gone)
            if idx.size == 0:
                continue
            breaks = np.flatnonzero(np.diff(idx) > 1) + 1
            for run in np.split(idx, breaks):
                if run.size >= self.min_stroke_points:
                    kept.append(Stroke(
                        t_s=s.t_s[run], points_px=s.points_px[run],
                        depth_m=None if s.depth_m is None else s.depth_m[run],
                        color_rgb=s.color_rgb))
        self.strokes = kept
        return removed

    def _on_confirm(self, c: OperatorCommand) -> list[Effect]:
        if self.state in ON_GROUND:
            return self._refuse(c, "cannot confirm: the swarm is on the ground")
        if self.state not in EDITABLE:
            return self._refuse(c, f"cannot confirm while {self.state}")
        self._end_stroke(c.t_s, "confirm")
        if not self.strokes:
            return self._refuse(c, "nothing drawn to confirm")
        drawing = self.drawing()
        self.pending = drawing
        self._log("confirm", t_s=c.t_s, formation=self.formation,
                  drawing=drawing_to_json(drawing))
        self._go(SessionState.CONFIRMED, c.t_s, "confirm")
        return [PlanAndFly(drawing, self.formation)]

    def _on_land(self, c: OperatorCommand) -> list[Effect]:
        if self.state in ON_GROUND:
            return self._refuse(c, "cannot land: the swarm is on the ground")
        if self.state is SessionState.LANDING:
            return self._refuse(c, "already landing")
        self._end_stroke(c.t_s, "land")
        self._go(SessionState.LANDING, c.t_s, c.kind)
        return [Land()]

    _on_land_all = _on_land

    def _on_return_all(self, c: OperatorCommand) -> list[Effect]:
        if self.state in ON_GROUND:
            return self._refuse(c, "cannot return: the swarm is on the ground")
        self._end_stroke(c.t_s, "return")
        self._go(SessionState.LANDING, c.t_s, "return_all")
        return [ReturnHome()]

    def _on_hold_all(self, c: OperatorCommand) -> list[Effect]:
        if self.state in ON_GROUND:
            return self._refuse(c, "cannot hold: the swarm is on the ground")
        if self.state in (SessionState.FLYING, SessionState.PLANNING, SessionState.CONFIRMED,
                          SessionState.FOLLOWING):
            # the painting is abandoned; what was drawn stays on the canvas
            self._go(SessionState.AIRBORNE, c.t_s, "hold_all")
        return [Hold()]

    def _on_toggle_follow(self, c: OperatorCommand) -> list[Effect]:
        if self.state is SessionState.FOLLOWING:
            self._go(SessionState.AIRBORNE, c.t_s, "toggle_follow")
            return [StopFollow()]
        if self.state not in EDITABLE:
            return self._refuse(c, f"cannot follow the hand while {self.state}")
        self._end_stroke(c.t_s, "follow")
        self._go(SessionState.FOLLOWING, c.t_s, "toggle_follow")
        return [StartFollow(self.formation)]

    def _on_next_formation(self, c: OperatorCommand) -> list[Effect]:
        if self.state in (SessionState.CONFIRMED, SessionState.PLANNING, SessionState.FLYING,
                          SessionState.LANDING):
            return self._refuse(c, f"cannot change formation while {self.state}")
        self.formation_index = (self.formation_index + 1) % len(self.formations)
        self._log("formation", t_s=c.t_s, formation=self.formation)
        return [FormationChanged(self.formation)]

    def _on_hand_lost(self, c: OperatorCommand) -> list[Effect]:
        self._pen_mode = None
        self._end_stroke(c.t_s, "hand_lost")
        if self.state is SessionState.FOLLOWING:
            return [Hold()]
        return []

    # ---- feedback from the live loop -------------------------------------------------------

    def planning_started(self, t_s: float) -> None:
        self._feedback("planning_started", t_s)
        self._require(SessionState.CONFIRMED, "planning_started")
        self._go(SessionState.PLANNING, t_s, "planning")

    def plan_ready(self, t_s: float, summary: dict) -> None:
        self._feedback("plan_ready", t_s, summary=summary)
        self._require(SessionState.PLANNING, "plan_ready")
        self.last_plan = summary
        self._go(SessionState.FLYING, t_s, "plan ready")

    def plan_failed(self, t_s: float, reason: str) -> None:
        """The plan was rejected (safety, separation...): back to drawing, the strokes kept."""
        self._feedback("plan_failed", t_s, reason=reason)
        if self.state not in (SessionState.CONFIRMED, SessionState.PLANNING):
            return
        self.pending = None
        self.last_refusal = Refusal(t_s, "confirm", self.state, f"plan rejected: {reason}")
        self._go(SessionState.DRAWING, t_s, "plan failed")

    def vehicle_result(self, t_s: float, vehicle: str, result: dict) -> None:
        self._feedback("vehicle_result", t_s, vehicle=vehicle, result=result)
        self.vehicle_results[vehicle] = result

    def flight_finished(self, t_s: float, ok: bool, detail: str = "") -> None:
        """The swarm finished (ok) or aborted the painting. A stale report is only journaled."""
        self._feedback("flight_finished", t_s, ok=ok, detail=detail)
        if self.state is not SessionState.FLYING:
            return
        if ok and self.pending is not None:
            self.flown.append(self.pending)
            self.strokes = []
        elif not ok:
            self.last_refusal = Refusal(t_s, "confirm", self.state, f"flight failed: {detail}")
        self.pending = None
        self._go(SessionState.DRAWING, t_s, "flight finished" if ok else "flight failed")

    def landed(self, t_s: float) -> None:
        self._feedback("landed", t_s)
        if self.state is not SessionState.LANDING:
            return
        self._go(SessionState.LANDED, t_s, "landed")

    def takeoff_failed(self, t_s: float, reason: str) -> None:
        self._feedback("takeoff_failed", t_s, reason=reason)
        if self.state is not SessionState.AIRBORNE:
            return
        self.last_refusal = Refusal(t_s, "takeoff", self.state, f"take-off failed: {reason}")
        self._go(SessionState.LANDED, t_s, "takeoff failed")

    def _require(self, state: SessionState, what: str) -> None:
        if self.state is not state:
            raise SessionError(f"{what} reported while the session is {self.state}, "
                               f"expected {state}")

    def _feedback(self, what: str, t_s: float, **fields: Any) -> None:
        self._log("feedback", t_s=t_s, what=what, **fields)

    def _log(self, type_: str, **fields: Any) -> None:
        if self._journal is None:
            return
        event = {"type": type_, **fields}
        if self._wall_clock is not None:
            event["wall_unix_s"] = self._wall_clock()
        self._journal.append(event)


FEEDBACK = ("planning_started", "plan_ready", "plan_failed", "vehicle_result", "flight_finished",
            "landed", "takeoff_failed")


def apply_feedback(session: Session, event: dict) -> None:
    """Re-apply a journaled feedback event (used by replay). A malformed one raises KeyError,
    TypeError, ValueError or SessionError."""
    what = event["what"]
    t = _number(event["t_s"], "t_s")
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
