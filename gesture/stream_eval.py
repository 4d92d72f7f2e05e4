"""Labelled landmark rows replayed as a camera stream through the `CommandRecognizer`.

Per-frame accuracy is not what the operator lives with: the recognizer acts only on a gesture held
for 0.25-1 s. This replays labelled rows in file order as frames at `fps`; each run of rows with
one (source, person, source label) is one take, and the hand leaves the picture for `gap_s`
between takes. A command is *right* when it is the one mapped to the take's label and *false*
otherwise; "pen" samples, "pen_up" and "hand_lost" are bookkeeping and not counted. A false
take-off, confirm or land is the failure the debouncing exists to prevent.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass

import numpy as np

from gesture.classifier import GestureReading
from gesture.commands import CommandConfig, CommandRecognizer
from gesture.datasets import CLASSES, LandmarkSet
from gesture.hand import HandLandmarks
from gesture.reject import NONE, RejectRule

_NOT_COUNTED = ("pen", "pen_up", "hand_lost")
_FRAME_PX = (640, 480)


@dataclass(frozen=True)
class StreamReport:
    """Commands of a replayed stream. false_commands: {(label, command): count}."""

    frames: int
    takes: int
    duration_s: float
    right_commands: dict[str, int]
    false_commands: dict[tuple[str, str], int]

    @property
    def n_false(self) -> int:
        return sum(self.false_commands.values())

    def n_false_of(self, kinds: tuple[str, ...]) -> int:
        return sum(n for (_, kind), n in self.false_commands.items() if kind in kinds)

    def to_json(self) -> dict:
        return {"frames": self.frames, "takes": self.takes,
                "duration_s": round(self.duration_s, 2), "right_commands": self.right_commands,
                "false_commands": {f"{lab}->{kind}": n
                                   for (lab, kind), n in sorted(self.false_commands.items())},
                "n_false": self.n_false}


def _hand(points: np.ndarray, t_s: float) -> HandLandmarks:
    """A frame-sized hand for the recognizer's pen/depth (any scale: only the gesture matters)."""
    p = np.asarray(points, dtype=np.float64)[:, :2]
    p = p - p[0]
    span = max(float(np.abs(p).max()), 1e-9)
    p = p * (100.0 / span) + np.array([_FRAME_PX[0] / 2, _FRAME_PX[1] / 2])
    norm = np.c_[p[:, 0] / _FRAME_PX[0], p[:, 1] / _FRAME_PX[1], np.full(21, np.nan)]
    return HandLandmarks(norm, None, "Right", 1.0, t_s, _FRAME_PX)


def replay_as_stream(data: LandmarkSet, probs: np.ndarray, config: CommandConfig | None = None,
                     fps: float = 30.0, gap_s: float = 1.0,
                     reject: RejectRule | None = None) -> StreamReport:
    """Replay `data` (file order) with per-row class probabilities `probs` (N, len(CLASSES)),
    decided by the reject rule `reject` (a rejected hand reads `none`, 1 - p)."""
    probs = np.asarray(probs, dtype=np.float64)
    if probs.shape != (len(data), len(CLASSES)):
        raise ValueError(f"probs must have shape ({len(data)}, {len(CLASSES)}), got {probs.shape}")
    rec = CommandRecognizer(config)
    mapping = rec.config.mapping
    dt = 1.0 / fps
    t, takes, prev = 0.0, 0, None
    right: Counter[str] = Counter()
    false: Counter[tuple[str, str]] = Counter()
    for i in range(len(data)):
        take = (data.source[i], data.group[i], data.orig_label[i], data.labels[i])
        if take != prev:
            for _ in range(max(1, round(gap_s * fps))):
                t += dt
                rec.update(None, None, t)
            prev, takes = take, takes + 1
        t += dt
        k = int(np.argmax(probs[i]))
        conf = float(probs[i, k])
        if reject is not None and int(reject.decide(probs[i:i + 1])[0]) != k:
            k, conf = NONE, 1.0 - conf
        reading = GestureReading(CLASSES[k], conf,
                                 {c: float(v) for c, v in zip(CLASSES, probs[i], strict=True)})
        for cmd in rec.update(reading, _hand(data.points[i], t), t):
            if cmd.kind in _NOT_COUNTED:
                continue
            if cmd.kind == mapping.get(str(data.labels[i])):
                right[cmd.kind] += 1
            else:
                false[(str(data.labels[i]), cmd.kind)] += 1
    return StreamReport(len(data), takes, t, dict(right), dict(false))
