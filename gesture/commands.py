"""Operator commands from a stream of gesture readings: debounced, with hysteresis and hand loss.

`CommandRecognizer.update(reading, hand, t_s)` is called once per frame (reading/hand None when
no hand was found) and returns the commands of that frame:

- a gesture becomes *active* after it was read with confidence >= `enter` for `hold_s` seconds and
  `hold_frames` frames in a row (`long_hold_*` for take-off, confirm and land); its mapped command
  is emitted once. It stays active while read with confidence >= `stay` (or while it is the most
  probable class at >= `stay` of a frame the classifier's reject rule read as `none`);
  `release_frames` frames of anything else release it. So one wrong frame never triggers or
  ends anything, and a one-shot command (take-off, land, ...) fires again only after the hand
  showed something else.
- "draw" and "erase" open a stroke: the confirming frame's command carries the pen, then a "pen"
  command with `pen_px` and `depth_m` follows on every frame the gesture is still read; the stroke
  is closed by exactly one "pen_up" — when the draw/erase gesture is released (by the five /
  pen-up gesture, another gesture, or uncertainty) or before "hand_lost". A "pen_up" mapping with
  no open stroke emits nothing.
- no hand for `hand_lost.after_s` seconds -> "hand_lost" once (until a hand is seen again).
- gesture `none` (or any gesture not in the mapping) is a valid active state with no command.

The pen is the index fingertip (landmark 8) in pixels (u right, v down). Depth = the hand's
distance from the camera by the pinhole model: f_px = (W / 2) / tan(hfov / 2), and the palm's
pixels-per-metre is the larger of |MCP5-MCP17|_px / palm_width_m and |wrist-MCP9|_px /
palm_length_m (the larger one is the less foreshortened), depth_m = f_px / (px per metre).
"""

from __future__ import annotations

import math
import time
import tomllib
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from gesture.classifier import GestureReading
from gesture.datasets import CLASSES
from gesture.errors import ConfigError
from gesture.hand import INDEX_MCP, INDEX_TIP, MIDDLE_MCP, PINKY_MCP, WRIST, HandLandmarks

COMMAND_KINDS = ("takeoff", "draw", "pen_up", "erase", "confirm", "land", "next_formation",
                 "toggle_follow")
STROKE_KINDS = ("draw", "erase")
DEFAULT_COMMANDS_TOML = Path(__file__).resolve().parent / "default_commands.toml"


@dataclass(frozen=True)
class Command:
    """One operator command. kind: a COMMAND_KINDS member, "pen" (a stroke sample) or
    "hand_lost"; pen_px: index fingertip (u, v) pixels or None; depth_m: hand-camera distance."""

    kind: str
    t_s: float
    pen_px: tuple[float, float] | None
    depth_m: float | None
    gesture: str | None
    confidence: float | None


@dataclass(frozen=True)
class CommandConfig:
    """Recognizer settings; see gesture/default_commands.toml for their meaning."""

    mapping: dict[str, str] = field(default_factory=lambda: {
        "thumbs up": "takeoff", "one": "draw", "five": "pen_up", "two": "erase",
        "okay": "confirm", "rock": "land", "three": "next_formation", "four": "toggle_follow"})
    hold_s: float = 0.25
    hold_frames: int = 5
    long_hold_s: float = 1.0
    long_hold_frames: int = 20
    long_hold_kinds: tuple[str, ...] = ("takeoff", "confirm", "land")
    release_frames: int = 3
    enter_confidence: float = 0.85
    stay_confidence: float = 0.6
    hand_lost_s: float = 0.4
    hfov_deg: float = 60.0
    palm_width_m: float = 0.08
    palm_length_m: float = 0.095

    def __post_init__(self) -> None:
        for g, k in self.mapping.items():
            if g not in CLASSES:
                raise ConfigError(f"mapping: unknown gesture {g!r} (classes: {list(CLASSES)})")
            if k not in COMMAND_KINDS:
                raise ConfigError(f"mapping: {g!r} -> unknown command {k!r} "
                                  f"(kinds: {list(COMMAND_KINDS)})")
        for k in self.long_hold_kinds:
            if k not in COMMAND_KINDS:
                raise ConfigError(f"long_hold_kinds: unknown command {k!r}")
        if not 0.0 <= self.stay_confidence <= self.enter_confidence <= 1.0:
            raise ConfigError("need 0 <= confidence.stay <= confidence.enter <= 1, got "
                              f"{self.stay_confidence}, {self.enter_confidence}")
        if min(self.hold_frames, self.long_hold_frames, self.release_frames) < 1:
            raise ConfigError("hold_frames, long_hold_frames and release_frames must be >= 1")
        if min(self.hold_s, self.long_hold_s, self.hand_lost_s) < 0:
            raise ConfigError("hold and hand-lost times must be >= 0")
        if not 1.0 < self.hfov_deg < 179.0:
            raise ConfigError(f"camera.hfov_deg must be in (1, 179), got {self.hfov_deg}")
        if self.palm_width_m <= 0 or self.palm_length_m <= 0:
            raise ConfigError("camera.palm_width_m and palm_length_m must be > 0")

    @classmethod
    def from_toml(cls, path: str | Path = DEFAULT_COMMANDS_TOML) -> CommandConfig:
        path = Path(path)
        try:
            doc = tomllib.loads(path.read_text())
        except OSError as exc:
            raise ConfigError(f"cannot read command config {path}: {exc.strerror}") from exc
        except tomllib.TOMLDecodeError as exc:
            raise ConfigError(f"{path}: invalid TOML: {exc}") from exc
        known = {"mapping": None, "hold": {"hold_s", "hold_frames", "long_hold_s",
                                           "long_hold_frames", "long_hold_kinds",
                                           "release_frames"},
                 "confidence": {"enter", "stay"}, "hand_lost": {"after_s"},
                 "camera": {"hfov_deg", "palm_width_m", "palm_length_m"}}
        for sec, keys in doc.items():
            if sec not in known:
                raise ConfigError(f"{path}: unknown section [{sec}]")
            if keys is not None and known[sec] is not None:
                extra = set(keys) - known[sec]
                if extra:
                    raise ConfigError(f"{path}: unknown key(s) {sorted(extra)} in [{sec}]")
        hold, conf = doc.get("hold", {}), doc.get("confidence", {})
        cam, lost = doc.get("camera", {}), doc.get("hand_lost", {})
        d = cls()
        try:
            return cls(
                mapping=dict(doc.get("mapping", d.mapping)),
                hold_s=float(hold.get("hold_s", d.hold_s)),
                hold_frames=int(hold.get("hold_frames", d.hold_frames)),
                long_hold_s=float(hold.get("long_hold_s", d.long_hold_s)),
                long_hold_frames=int(hold.get("long_hold_frames", d.long_hold_frames)),
                long_hold_kinds=tuple(hold.get("long_hold_kinds", d.long_hold_kinds)),
                release_frames=int(hold.get("release_frames", d.release_frames)),
                enter_confidence=float(conf.get("enter", d.enter_confidence)),
                stay_confidence=float(conf.get("stay", d.stay_confidence)),
                hand_lost_s=float(lost.get("after_s", d.hand_lost_s)),
                hfov_deg=float(cam.get("hfov_deg", d.hfov_deg)),
                palm_width_m=float(cam.get("palm_width_m", d.palm_width_m)),
                palm_length_m=float(cam.get("palm_length_m", d.palm_length_m)))
        except (TypeError, ValueError) as exc:
            if isinstance(exc, ConfigError):
                raise
            raise ConfigError(f"{path}: bad value: {exc}") from exc


def pen_px(hand: HandLandmarks) -> tuple[float, float]:
    """The index fingertip in pixels (u right, v down)."""
    u, v = hand.landmarks_px()[INDEX_TIP, :2]
    return float(u), float(v)


def hand_depth_m(hand: HandLandmarks, hfov_deg: float = 60.0, palm_width_m: float = 0.08,
                 palm_length_m: float = 0.095) -> float:
    """Distance hand-camera (m) from the palm's size in the image (pinhole model, see module)."""
    p = hand.landmarks_px()[:, :2]
    w_px = hand.image_size_px[0]
    f_px = (w_px / 2.0) / math.tan(math.radians(hfov_deg) / 2.0)
    px_per_m = max(float(np.linalg.norm(p[INDEX_MCP] - p[PINKY_MCP])) / palm_width_m,
                   float(np.linalg.norm(p[WRIST] - p[MIDDLE_MCP])) / palm_length_m)
    if px_per_m <= 0:
        return math.inf
    return f_px / px_per_m


class CommandRecognizer:
    """Debounced commands from per-frame readings (see module docstring). One per operator."""

    def __init__(self, config: CommandConfig | None = None,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.config = config or CommandConfig()
        self._clock = clock
        self._active: str | None = None
        self._misses = 0
        self._cand: str | None = None
        self._cand_t0 = 0.0
        self._cand_n = 0
        self._stroke_open = False
        self._last_hand_t: float | None = None
        self._lost_sent = False

    @property
    def active_gesture(self) -> str | None:
        return self._active

    @property
    def stroke_open(self) -> bool:
        return self._stroke_open

    def _counted(self, reading: GestureReading | None) -> str | None:
        """The gesture this frame counts as, None if none is read with enough confidence. The
        active gesture also stays while it is the most probable class at >= `stay` in the
        reading's probabilities although the classifier's reject rule read the frame as `none`:
        the reject thresholds keep odd hands from starting commands, not held ones from
        continuing (they broke strokes otherwise)."""
        if reading is None:
            return None
        cfg = self.config
        if reading.gesture == self._active:
            return reading.gesture if reading.confidence >= cfg.stay_confidence else None
        if self._active is not None and reading.gesture == "none" and reading.probs:
            p = reading.probs.get(self._active, 0.0)
            if p >= cfg.stay_confidence and p >= max(reading.probs.values()):
                return self._active
        return reading.gesture if reading.confidence >= cfg.enter_confidence else None

    def _cmd(self, kind: str, t_s: float, hand: HandLandmarks | None,
             reading: GestureReading | None) -> Command:
        cfg = self.config
        pen = depth = None
        if hand is not None:
            pen = pen_px(hand)
            depth = hand_depth_m(hand, cfg.hfov_deg, cfg.palm_width_m, cfg.palm_length_m)
        return Command(kind, t_s, pen, depth, None if reading is None else reading.gesture,
                       None if reading is None else reading.confidence)

    def _close_stroke(self, out: list[Command], t_s: float, hand, reading) -> None:
        if self._stroke_open:
            out.append(self._cmd("pen_up", t_s, hand, reading))
            self._stroke_open = False

    def update(self, reading: GestureReading | None, hand: HandLandmarks | None,
               t_s: float | None = None) -> list[Command]:
        cfg = self.config
        t = self._clock() if t_s is None else float(t_s)
        out: list[Command] = []
        if hand is None:
            self._cand, self._cand_n = None, 0
            lost_since = self._last_hand_t
            if not self._lost_sent and lost_since is not None and t - lost_since >= cfg.hand_lost_s:
                self._close_stroke(out, t, None, None)
                self._active, self._misses = None, 0
                out.append(Command("hand_lost", t, None, None, None, None))
                self._lost_sent = True
            return out
        self._last_hand_t = t
        self._lost_sent = False
        g = self._counted(reading)
        # the active gesture: kept, or released after release_frames other frames
        if self._active is not None:
            if g == self._active:
                self._misses = 0
                if self._stroke_open:
                    out.append(self._cmd("pen", t, hand, reading))
                return out
            self._misses += 1
            if self._misses >= cfg.release_frames:
                self._close_stroke(out, t, hand, reading)
                self._active, self._misses = None, 0
        # a candidate gesture becomes active after its hold
        if g is None:
            self._cand, self._cand_n = None, 0
            return out
        if g != self._cand:
            self._cand, self._cand_t0, self._cand_n = g, t, 0
        self._cand_n += 1
        kind = cfg.mapping.get(g)
        long = kind in cfg.long_hold_kinds
        hold_s = cfg.long_hold_s if long else cfg.hold_s
        hold_n = cfg.long_hold_frames if long else cfg.hold_frames
        if self._cand_n >= hold_n and t - self._cand_t0 >= hold_s:
            self._close_stroke(out, t, hand, reading)
            self._active, self._misses = g, 0
            self._cand, self._cand_n = None, 0
            if kind in STROKE_KINDS:
                out.append(self._cmd(kind, t, hand, reading))
                self._stroke_open = True
            elif kind is not None and kind != "pen_up":
                out.append(self._cmd(kind, t, hand, reading))
        return out
