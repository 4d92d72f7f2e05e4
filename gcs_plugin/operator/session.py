"""The operator session: what the operator has drawn and where the show stands.

(~450 lines, on purpose: one state machine, whose transitions read best side by side in one
class. Its parts live apart: commands `operator.commands`, effects `operator.effects`, strokes and
the eraser `operator.strokes`, the drawing JSON `operator.drawing_json`; replaying journaled
feedback is `operator.journal.apply_feedback`.)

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
(`operator.commands.command_problem` says what is wrong with a command; replay uses it to
reject a bad journal).

Frames: pen positions are image pixels (u right, v down), depth is the hand's distance from the
camera in metres (None when unknown, e.g. mouse input).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from enum import StrEnum
from typing import Any, Protocol

import numpy as np

from gcs_plugin.errors import SessionError
from gcs_plugin.operator.commands import (
    ADOPT_ERRORS,
    COMMAND_KINDS,
    OperatorCommand,
    command_problem,
    is_real,
)
from gcs_plugin.operator.drawing_json import drawing_to_json
from gcs_plugin.operator.effects import (
    Effect,
    FollowTarget,
    FormationChanged,
    Hold,
    Land,
    PlanAndFly,
    ReturnHome,
    StartFollow,
    StopFollow,
    TakeOff,
)
from gcs_plugin.operator.strokes import StrokeBuffer, erase_at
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


@dataclass(frozen=True)
class Refusal:
    """A command the session did not accept, and why (shown to the operator)."""

    t_s: float
    kind: str
    state: SessionState
    reason: str


class EventSink(Protocol):
    """Where the session journals its events (see `gcs_plugin.operator.journal.Journal`)."""

    def append(self, event: dict) -> None: ...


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
        self._pen: StrokeBuffer | None = None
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
        t_s = float(t) if is_real(t) and math.isfinite(t) else 0.0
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
            self._pen = StrokeBuffer()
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
        self.strokes, removed = erase_at(self.strokes, at_px, self.erase_radius_px,
                                         self.min_stroke_points)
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
