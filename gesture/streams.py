"""Evaluation streams made from real rows: relaxed hands with real gestures spliced in, jittered
like a webcam's tracking, replayed through the classifier and the `CommandRecognizer`.

A stream is what an operator shows a 30 FPS camera for minutes: a relaxed hand (a real HaGRIDv2
`no_gesture` row) held for 1-4 s, a change of pose to another relaxed hand over 0.2-0.5 s, and,
after every `splice_every` relaxed holds, a real gesture row held for 1.5-2.5 s and let go again.
Changes of pose interpolate the two real hands in the canonical palm frame with their in-plane
orientation (`gesture.hard_negatives.render`), so the frames between a relaxed hand and a
gesture are in-between hands, as in a real transition. Webcam-like tracking on top (all seeded):
per-frame landmark noise (`jitter_palm` x the palm size, MediaPipe's frame-to-frame wobble), a
smoothed random walk of the hand's position, in-plane angle and size, and tracking drop-outs (a 1-5
frame gap with no hand, `dropout_p` per frame).

Scoring (`score_stream`): every spliced gesture is an *intended* command (its mapped kind; five =
pen_up and unmapped labels intend none). A command issued while a spliced gesture is shown (from
its first transition frame to `late_s` after its hold) of the intended kind is *right*, once per
splice; anything else is *false*: a command during relaxed hands, a second command of the same
splice (a broken stroke re-opened, a double take-off), a wrong kind. "pen", "pen_up" and
"hand_lost" are bookkeeping. `false_per_min` is per minute of stream, `false_per_relaxed_min` per
minute of relaxed hands shown.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass

import numpy as np

from gesture.commands import CommandConfig, CommandRecognizer
from gesture.hand import HandLandmarks
from gesture.hard_negatives import pose, render
from gesture.stats import rate_ci

FRAME_PX = (640, 480)
_NOT_COUNTED = ("pen", "pen_up", "hand_lost")


@dataclass(frozen=True)
class StreamConfig:
    fps: float = 30.0
    relaxed_hold_s: tuple[float, float] = (1.0, 4.0)
    gesture_hold_s: tuple[float, float] = (1.5, 2.5)
    transition_s: tuple[float, float] = (0.2, 0.5)
    splice_every: int = 3               # a real gesture after every n relaxed holds; 0 = never
    palm_px: tuple[float, float] = (45.0, 90.0)
    jitter_palm: float = 0.012          # per-frame landmark noise, fraction of the palm size
    walk_px_per_sqrt_s: float = 25.0    # random walk of the hand's position
    walk_deg_per_sqrt_s: float = 4.0    # ... of its in-plane angle
    walk_log_scale_per_sqrt_s: float = 0.03
    dropout_p: float = 0.004            # chance per frame that a 1-5 frame tracking gap starts
    late_s: float = 0.5                 # a splice's command may come this long after its hold


@dataclass(frozen=True)
class Splice:
    label: str
    t0_s: float   # first frame of the change of pose into the gesture
    t1_s: float   # last frame the gesture is held


@dataclass(frozen=True)
class Stream:
    """points_px: (T, 21, 3) pixels in a FRAME_PX frame (v down, z NaN); present: (T,) bool."""

    t_s: np.ndarray
    points_px: np.ndarray
    present: np.ndarray
    splices: tuple[Splice, ...]
    relaxed_s: float


def _schedule(n_relaxed: int, n_gest: int, cfg: StreamConfig, rng: np.random.Generator,
              holds: int) -> list[tuple[str, int, int, int]]:
    """[(kind "relaxed"|"gesture", row, hold frames, transition frames into it)]."""
    fr = lambda lo_hi: max(1, round(rng.uniform(*lo_hi) * cfg.fps))  # noqa: E731
    plan = []
    order = rng.permutation(np.resize(rng.permutation(n_relaxed), holds))
    for i, r in enumerate(order):
        plan.append(("relaxed", int(r), fr(cfg.relaxed_hold_s), fr(cfg.transition_s)))
        if n_gest and cfg.splice_every and i % cfg.splice_every == cfg.splice_every - 1:
            plan.append(("gesture", int(rng.integers(n_gest)), fr(cfg.gesture_hold_s),
                         fr(cfg.transition_s)))
    return plan


def _walk(n: int, step: float, rng: np.random.Generator, lim: float | None = None,
          smooth: int = 15) -> np.ndarray:
    """A random walk of n frames (std `step` per frame), smoothed over `smooth` frames (a hand
    drifts, it does not shake: the shake is the per-frame landmark noise), folded into +-lim."""
    x = np.cumsum(rng.normal(0.0, step, n + smooth - 1))
    x = np.convolve(x, np.full(smooth, 1.0 / smooth), mode="valid")
    if lim is not None:  # fold back into [-lim, lim]
        x = lim - np.abs(np.mod(x + lim, 4 * lim) - 2 * lim)
    return x


def make_stream(relaxed_points: np.ndarray, gesture_points: np.ndarray, gesture_labels,
                cfg: StreamConfig, rng: np.random.Generator, holds: int) -> Stream:
    """A stream of `holds` relaxed-hand holds (rows of `relaxed_points`, each used in turn) with
    `gesture_points` rows spliced in (see module). Points (N, 21, 2|3) isotropic image units."""
    rc, ra, _, _ = pose(np.asarray(relaxed_points, dtype=np.float64))
    if len(gesture_points):
        gc, ga, _, _ = pose(np.asarray(gesture_points, dtype=np.float64))
    plan = _schedule(len(rc), len(gesture_points), cfg, rng, holds)
    shapes, angles, splices, kinds = [], [], [], []
    prev_shape, prev_ang = rc[plan[0][1]], ra[plan[0][1]]
    for kind, row, hold, trans in plan:
        shape, ang = (rc[row], ra[row]) if kind == "relaxed" else (gc[row], ga[row])
        t = (np.arange(1, trans + 1) / trans)[:, None, None]
        dang = np.angle(np.exp(1j * (ang - prev_ang)))
        shapes += [(1 - t) * prev_shape + t * shape, np.repeat(shape[None], hold, axis=0)]
        angles += [prev_ang + t[:, 0, 0] * dang, np.full(hold, prev_ang + dang)]
        kinds += [kind] * (trans + hold)
        if kind == "gesture":
            start = sum(len(a) for a in angles[:-2])
            splices.append((str(gesture_labels[row]), start, start + trans + hold - 1))
        prev_shape, prev_ang = shape, prev_ang + dang
    shape, ang = np.concatenate(shapes), np.concatenate(angles)
    n, sq = len(ang), np.sqrt(1.0 / cfg.fps)
    palm = rng.uniform(*cfg.palm_px) * np.exp(_walk(n, cfg.walk_log_scale_per_sqrt_s * sq, rng,
                                                    0.3))
    ang = ang + np.deg2rad(_walk(n, cfg.walk_deg_per_sqrt_s * sq, rng, 20.0))
    pts = render(shape, ang, palm)
    pts[..., :2] += rng.normal(0.0, 1.0, (n, 21, 2)) * (cfg.jitter_palm * palm)[:, None, None]
    w, h = FRAME_PX
    centre = np.stack([w / 2 + _walk(n, cfg.walk_px_per_sqrt_s * sq, rng, w / 2 - 120),
                       h / 2 + 60 + _walk(n, cfg.walk_px_per_sqrt_s * sq, rng, 80)], axis=1)
    pts[..., :2] += centre[:, None, :]
    present = np.ones(n, dtype=bool)
    for s in np.flatnonzero(rng.random(n) < cfg.dropout_p):
        present[s:s + int(rng.integers(1, 6))] = False
    t_s = np.arange(n) / cfg.fps
    sp = tuple(Splice(lab, float(t_s[a]), float(t_s[b])) for lab, a, b in splices)
    relaxed_s = float(np.sum(np.array(kinds) == "relaxed")) / cfg.fps
    return Stream(t_s, pts, present, sp, relaxed_s)


@dataclass(frozen=True)
class StreamScore:
    minutes: float
    relaxed_minutes: float
    intended: int
    right: int
    false_commands: dict[str, int]   # "shown->command": count ("relaxed->takeoff", ...)

    @property
    def n_false(self) -> int:
        return sum(self.false_commands.values())

    def to_json(self) -> dict:
        return {"minutes": round(self.minutes, 2),
                "relaxed_minutes": round(self.relaxed_minutes, 2),
                "intended_commands": self.intended, "right_commands": self.right,
                "missed_commands": self.intended - self.right, "n_false": self.n_false,
                "false_per_min": round(self.n_false / max(self.minutes, 1e-9), 4),
                "false_per_relaxed_min": round(self.n_false / max(self.relaxed_minutes, 1e-9), 4),
                "false_per_10_relaxed_min_ci95": _ci10(self.n_false, self.relaxed_minutes),
                "false_commands": dict(sorted(self.false_commands.items()))}

    @staticmethod
    def combine(scores: list[StreamScore]) -> StreamScore:
        false: Counter[str] = Counter()
        for s in scores:
            false.update(s.false_commands)
        return StreamScore(sum(s.minutes for s in scores), sum(s.relaxed_minutes for s in scores),
                           sum(s.intended for s in scores), sum(s.right for s in scores),
                           dict(false))


def _ci10(count: int, minutes: float) -> list[float] | None:
    """Exact 95 % interval of `count` events in `minutes`, as events per 10 minutes."""
    ci = rate_ci(count, minutes / 10.0)
    return None if ci is None else [round(ci[0], 4), round(ci[1], 4)]


def _hand(p_px: np.ndarray, t_s: float) -> HandLandmarks:
    w, h = FRAME_PX
    norm = np.c_[p_px[:, 0] / w, p_px[:, 1] / h, np.full(21, np.nan)]
    return HandLandmarks(norm, None, "Right", 1.0, t_s, FRAME_PX)


def replay(stream: Stream, classifier, config: CommandConfig | None = None) -> list:
    """Commands of the stream through `classifier` (a GestureClassifier) and a recognizer."""
    rec = CommandRecognizer(config)
    idx = np.flatnonzero(stream.present)
    probs = np.zeros((len(stream.t_s), len(classifier.classes)))
    for i in range(0, len(idx), 8192):
        b = idx[i:i + 8192]
        probs[b] = classifier.probs_from_points(stream.points_px[b])
    out = []
    for i, t in enumerate(stream.t_s):
        if not stream.present[i]:
            out += rec.update(None, None, float(t))
            continue
        reading = classifier.reading_from_probs(probs[i])
        out += rec.update(reading, _hand(stream.points_px[i], float(t)), float(t))
    return out


def score_stream(stream: Stream, commands: list, config: CommandConfig | None = None,
                 late_s: float = 0.5) -> StreamScore:
    """Right and false commands of a replayed stream (see module)."""
    mapping = (config or CommandConfig()).mapping
    intended = [mapping.get(s.label) if mapping.get(s.label) != "pen_up" else None
                for s in stream.splices]
    done = [False] * len(stream.splices)
    false: Counter[str] = Counter()
    right = 0
    for c in commands:
        if c.kind in _NOT_COUNTED:
            continue
        k = next((j for j, s in enumerate(stream.splices)
                  if s.t0_s <= c.t_s <= s.t1_s + late_s), None)
        if k is not None and c.kind == intended[k] and not done[k]:
            done[k], right = True, right + 1
        else:
            false[f"{'relaxed' if k is None else stream.splices[k].label}->{c.kind}"] += 1
    dt_s = float(stream.t_s[1] - stream.t_s[0]) if len(stream.t_s) > 1 else 0.0
    minutes = len(stream.t_s) * dt_s / 60.0
    return StreamScore(minutes, stream.relaxed_s / 60.0, sum(k is not None for k in intended),
                       right, dict(false))


def evaluate_streams(classifier, relaxed_points: np.ndarray, gesture_points: np.ndarray,
                     gesture_labels, minutes: float = 10.0, seed: int = 0,
                     cfg: StreamConfig | None = None,
                     config: CommandConfig | None = None) -> dict:
    """{"relaxed": score of relaxed-only streams, "spliced": with gestures spliced in}, about
    `minutes` of each (holds of the relaxed rows in turn, jitter seeded by `seed`)."""
    cfg = cfg or StreamConfig()
    rng = np.random.default_rng(seed)
    mean_hold_s = np.mean(cfg.relaxed_hold_s) + np.mean(cfg.transition_s)
    holds = max(1, round(minutes * 60.0 / mean_hold_s))
    out = {}
    for name, splice in (("relaxed", 0), ("spliced", cfg.splice_every)):
        c = StreamConfig(**{**cfg.__dict__, "splice_every": splice})
        n_h = holds if splice == 0 else max(1, round(holds * mean_hold_s * splice / (
            mean_hold_s * splice + np.mean(cfg.gesture_hold_s) + np.mean(cfg.transition_s))))
        s = make_stream(relaxed_points, gesture_points, gesture_labels, c, rng, n_h)
        out[name] = score_stream(s, replay(s, classifier, config), config, cfg.late_s)
    return out
