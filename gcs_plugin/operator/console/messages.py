"""The console's incoming messages: parsed and checked before anything acts on them.

A page (or a script) sends one JSON object per WebSocket text message (or per `POST
/api/command`):

- `{"type": "button", "action": "hold_all" | "land_all" | "return_all"}`
- `{"type": "mouse", "kind": "draw", "u": px, "v": px}` and `{"type": "mouse", "kind": "pen_up"}`
  (u, v: camera-image pixels, JSON numbers inside the image, 0 <= u <= width, 0 <= v <= height)
- `{"type": "target", "shape": "square" | "circle" | "triangle" | null}`

Anything else is a `BadMessage` whose text names what was wrong (the server answers it as
`{"type": "error", "detail": ...}`): not UTF-8 / not JSON / nested too deep, larger than
`MAX_MESSAGE_BYTES`, not an object, an unknown `type`, `action`, `kind` or `shape`, a field that
does not belong to the message, a coordinate that is not a JSON number (strings such as "nan" are
not numbers; JSON's NaN/Infinity extensions are not finite), or one outside the image.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass

from gcs_plugin.errors import SessionError
from mission.evaluation import SHAPES

BUTTONS = ("hold_all", "land_all", "return_all")
MOUSE_KINDS = ("draw", "pen_up")
#: the largest message accepted (bytes of UTF-8); the WebSocket itself closes at 16x this
MAX_MESSAGE_BYTES = 4096
FIELDS = {
    "button": frozenset({"type", "action"}),
    "mouse": frozenset({"type", "kind", "u", "v"}),
    "target": frozenset({"type", "shape"}),
}


class BadMessage(SessionError):
    """A console message that is not one the console understands; the text says why."""


@dataclass(frozen=True)
class ButtonPress:
    """A safety button: hold, land or return all vehicles."""

    action: str


@dataclass(frozen=True)
class MouseEvent:
    """Mouse drawing: `pen_px` (u, v) camera-image pixels for "draw", None for "pen_up"."""

    kind: str
    pen_px: tuple[float, float] | None


@dataclass(frozen=True)
class TargetChoice:
    """Show a practice target shape, or none."""

    shape: str | None


ConsoleMessage = ButtonPress | MouseEvent | TargetChoice


def _decode(data: str | bytes) -> object:
    size = len(data.encode("utf-8", "surrogatepass") if isinstance(data, str) else data)
    if size > MAX_MESSAGE_BYTES:
        raise BadMessage(f"message of {size} bytes is larger than {MAX_MESSAGE_BYTES}")
    try:
        return json.loads(data)
    except (json.JSONDecodeError, UnicodeDecodeError):
        raise BadMessage("message must be a JSON object with a 'type'") from None
    except RecursionError:
        raise BadMessage("message is nested too deeply") from None


def _coordinate(msg: dict, key: str, limit_px: int) -> float:
    if key not in msg:
        raise BadMessage(f"mouse draw needs numeric u, v: {key!r} is missing")
    x = msg[key]
    if isinstance(x, bool) or not isinstance(x, int | float):
        raise BadMessage(f"mouse draw needs numeric u, v: {key} is {type(x).__name__} "
                         f"{str(x)[:40]!r}, not a number")
    try:
        x = float(x)
    except OverflowError:
        x = math.inf
    if not math.isfinite(x):
        raise BadMessage(f"mouse draw: {key} = {x} is not finite")
    if not 0.0 <= x <= limit_px:
        raise BadMessage(f"mouse draw: {key} = {x:g} px is outside the image (0..{limit_px})")
    return x


def _choice(msg: dict, key: str, allowed: tuple, what: str) -> object:
    if key not in msg and None not in allowed:
        raise BadMessage(f"{msg['type']} message needs {key!r}")
    value = msg.get(key)
    if not isinstance(value, str | None) or value not in allowed:
        names = ", ".join(map(str, allowed))
        raise BadMessage(f"unknown {what} {repr(value)[:40]} (one of {names})")
    return value


def parse_message(data: str | bytes, image_size_px: tuple[int, int]) -> ConsoleMessage:
    """One incoming message checked and typed; `BadMessage` naming the problem otherwise."""
    msg = _decode(data)
    if not isinstance(msg, dict) or "type" not in msg:
        raise BadMessage("message must be a JSON object with a 'type'")
    kind = msg["type"]
    if not isinstance(kind, str) or kind not in FIELDS:
        raise BadMessage(f"unknown message type {repr(kind)[:40]} "
                         f"(one of {', '.join(FIELDS)})")
    extra = sorted(str(k)[:40] for k in msg.keys() - FIELDS[kind])
    if extra:
        raise BadMessage(f"{kind} message has unknown field(s) {', '.join(extra)}")
    if kind == "button":
        return ButtonPress(str(_choice(msg, "action", BUTTONS, "button")))
    if kind == "target":
        shape = _choice(msg, "shape", (*SHAPES, None), "target shape")
        return TargetChoice(None if shape is None else str(shape))
    mouse = str(_choice(msg, "kind", MOUSE_KINDS, "mouse kind"))
    if mouse == "pen_up":
        if "u" in msg or "v" in msg:
            raise BadMessage("mouse pen_up takes no u, v")
        return MouseEvent("pen_up", None)
    w, h = image_size_px
    return MouseEvent("draw", (_coordinate(msg, "u", w), _coordinate(msg, "v", h)))
