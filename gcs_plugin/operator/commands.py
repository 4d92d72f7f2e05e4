"""Operator commands: what the gesture recognizer, the console's mouse and its buttons send the
session (`OperatorCommand`), their kinds, and what makes one invalid (`command_problem`).

Frames: pen positions are image pixels (u right, v down), depth is the hand's distance from the
camera in metres (None when unknown, e.g. mouse input).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

# Command kinds the session understands (the recognizer's kinds, plus the console's buttons).
PEN_KINDS = frozenset({"draw", "pen"})
COMMAND_KINDS = frozenset({
    "takeoff", "draw", "pen", "pen_up", "erase", "confirm", "land", "next_formation",
    "toggle_follow", "hand_lost", "hold_all", "land_all", "return_all",
})
#: what adopting a duck-typed command can raise (attributes missing or of the wrong type)
ADOPT_ERRORS = (AttributeError, TypeError, ValueError, IndexError, KeyError, OverflowError)


def is_real(x: Any) -> bool:
    return isinstance(x, int | float | np.integer | np.floating) and not isinstance(x, bool)


def json_number(x: Any, name: str) -> float:
    """A JSON number as float; TypeError for anything else (strings, booleans, null)."""
    if not is_real(x):
        raise TypeError(f"{name} must be a number, got {type(x).__name__} {str(x)[:40]!r}")
    return float(x)


def is_finite_number(x: Any) -> bool:
    try:
        return is_real(x) and math.isfinite(x)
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
        return cls(kind=d["kind"], t_s=json_number(d["t_s"], "t_s"),
                   pen_px=None if pen is None else (json_number(pen[0], "u"),
                                                    json_number(pen[1], "v")),
                   depth_m=d.get("depth_m"), gesture=d.get("gesture"),
                   confidence=d.get("confidence"), source=d.get("source", "gesture"))


def command_problem(c: OperatorCommand) -> str | None:
    """What makes `c` not a valid command (None: valid). Checks types, finiteness and kinds;
    whether the command suits the session's state is `Session.handle`'s business."""
    if not isinstance(c.kind, str) or c.kind not in COMMAND_KINDS:
        return f"unknown command kind {str(c.kind)[:40]!r}"
    if not is_finite_number(c.t_s):
        return f"command {c.kind!r}: t_s {str(c.t_s)[:40]} is not a finite number"
    if c.pen_px is None:
        if c.kind in PEN_KINDS | {"erase"}:
            return f"command {c.kind!r} at t={c.t_s:.3f}s has no pen position"
    elif not (isinstance(c.pen_px, tuple) and len(c.pen_px) == 2
              and all(is_finite_number(x) for x in c.pen_px)):
        return f"command {c.kind!r} at t={c.t_s:.3f}s: pen {str(c.pen_px)[:60]} is not two " \
               "finite numbers"
    for name in ("depth_m", "confidence"):
        x = getattr(c, name)
        if x is not None and not is_finite_number(x):
            return f"command {c.kind!r} at t={c.t_s:.3f}s: {name} {str(x)[:40]} is not finite"
    if c.gesture is not None and not isinstance(c.gesture, str):
        return f"command {c.kind!r}: gesture must be a name, got {type(c.gesture).__name__}"
    if not isinstance(c.source, str):
        return f"command {c.kind!r}: source must be a name, got {type(c.source).__name__}"
    return None
