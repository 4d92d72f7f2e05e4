"""Hard negatives made from real rows: hands in transition between two gestures, and partial hands.

Both are labelled `none` and made from the training rows only (never from a held-out person):

- *transitions*: an interpolation between two real hands of one person showing two different
  gestures, at a fraction t in `t_range` (0.3-0.7: the middle of a change of pose, where neither
  gesture is shown). Shapes are interpolated in the canonical palm frame (`gesture.features`:
  wrist origin, palm up, palm size 1, one chirality), the in-plane orientation along the shorter
  arc, so the in-between hand is a hand, not two hands averaged across a rotation. Person =
  the row's `group` (webcam author, HaGRID user id); rows without one are not paired.
- *partial hands*: a real gesture hand cut by an image border that crosses its fingers; the
  landmarks past the border are clamped onto it (what the tracker reports when a hand enters or
  leaves the picture: fingers shortened to stubs). The border runs across the hand's extent along
  a direction within `partial_max_angle_deg` of the palm axis, at `partial_keep` (0.45-0.75) of
  the extent from the wrist side.

The other well-known negatives are real rows already: HaGRID's negative classes (call, dislike,
fist, mute, stop, stop_inverted), the webcam Close / THUMB DOWN rows, HaGRIDv2's relaxed hands
(`no_gesture`, `gesture.datasets.RELAXED_FILE`) and the turned thumbs up (`gesture.training`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gesture.datasets import LandmarkSet
from gesture.features import canonical_points

TRANSITION_SOURCE = "synthetic:transition"
PARTIAL_SOURCE = "synthetic:partial"


@dataclass(frozen=True)
class NegativeConfig:
    transitions_per_person: int = 300
    t_range: tuple[float, float] = (0.3, 0.7)
    min_shape_distance: float = 0.6   # skip pairs whose canonical shapes differ less (palm sizes)
    partials: int = 600
    partial_keep: tuple[float, float] = (0.45, 0.75)
    partial_max_angle_deg: float = 45.0


def pose(points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(canonical xy (N, 21, 2), angle (N,), scale (N,), mirrored (N,)) such that the row's
    wrist-relative y-up points are mirror^m(R(angle) * scale * canonical)."""
    c, _, _ = canonical_points(points)
    c = c[..., :2]
    q = points[..., :2] - points[:, :1, :2]
    q = q * np.array([1.0, -1.0])  # v down -> y up
    ang, scale, mir = np.zeros(len(q)), np.ones(len(q)), np.zeros(len(q), dtype=bool)
    for i in range(len(q)):
        best = None
        for m in (False, True):
            qi = q[i] * np.array([-1.0, 1.0]) if m else q[i]
            # 2-D Procrustes without reflection: angle of sum(c x q), sum(c . q)
            dot = float(np.sum(c[i] * qi))
            crs = float(np.sum(c[i, :, 0] * qi[:, 1] - c[i, :, 1] * qi[:, 0]))
            a = np.arctan2(crs, dot)
            s = np.hypot(dot, crs) / max(float(np.sum(c[i] ** 2)), 1e-12)
            r = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
            err = float(np.sum((qi - s * c[i] @ r.T) ** 2))
            if best is None or err < best[0]:
                best = (err, a, s, m)
        _, ang[i], scale[i], mir[i] = best
    return c, ang, scale, mir


def render(canon: np.ndarray, ang: np.ndarray, scale: np.ndarray) -> np.ndarray:
    """(N, 21, 3) wrist-relative isotropic image points (v down, z NaN) of canonical shapes
    turned by `ang` (radians, y up) and scaled by `scale`."""
    c, s = np.cos(ang)[:, None], np.sin(ang)[:, None]
    x = (c * canon[..., 0] - s * canon[..., 1]) * scale[:, None]
    y = (s * canon[..., 0] + c * canon[..., 1]) * scale[:, None]
    return np.stack([x, -y, np.full_like(x, np.nan)], axis=2)


def _negatives(points: np.ndarray, like: LandmarkSet, idx: np.ndarray, source: str,
               orig: list[str]) -> LandmarkSet:
    n = len(points)
    return LandmarkSet(points=points, labels=np.full(n, "none"), source=np.full(n, source),
                       group=like.group[idx], split=np.full(n, ""),
                       aspect_known=np.ones(n, dtype=bool), orig_label=np.array(orig, dtype=str))


def transitions(data: LandmarkSet, cfg: NegativeConfig, rng: np.random.Generator) -> LandmarkSet:
    """Interpolated hands between two gestures of one person (see module), labelled `none`."""
    gest = np.flatnonzero((data.labels != "none") & (data.group != ""))
    canon, ang, scale, _ = pose(data.points[gest]) if len(gest) else (None,) * 4
    pts, src, orig = [], [], []
    for person in np.unique(data.group[gest]):
        rows = np.flatnonzero(data.group[gest] == person)
        if len(np.unique(data.labels[gest[rows]])) < 2:
            continue
        a = rng.choice(rows, cfg.transitions_per_person * 3)
        b = rng.choice(rows, cfg.transitions_per_person * 3)
        ok = data.labels[gest[a]] != data.labels[gest[b]]
        ok &= np.linalg.norm(canon[a] - canon[b], axis=2).mean(axis=1) >= cfg.min_shape_distance
        a, b = a[ok][:cfg.transitions_per_person], b[ok][:cfg.transitions_per_person]
        t = rng.uniform(*cfg.t_range, len(a))
        shape = (1 - t)[:, None, None] * canon[a] + t[:, None, None] * canon[b]
        dang = np.angle(np.exp(1j * (ang[b] - ang[a])))
        pts.append(render(shape, ang[a] + t * dang, np.exp((1 - t) * np.log(scale[a])
                                                           + t * np.log(scale[b]))))
        src.append(gest[a])
        orig += [f"transition({data.labels[gest[i]]}>{data.labels[gest[j]]})"
                 for i, j in zip(a, b, strict=True)]
    if not pts:
        return data.subset(np.zeros(len(data), dtype=bool))
    return _negatives(np.concatenate(pts), data, np.concatenate(src), TRANSITION_SOURCE, orig)


def partial_hands(data: LandmarkSet, cfg: NegativeConfig,
                  rng: np.random.Generator) -> LandmarkSet:
    """Gesture hands cut by an image border across their fingers (see module), as `none`."""
    gest = np.flatnonzero(data.labels != "none")
    if not len(gest) or cfg.partials <= 0:
        return data.subset(np.zeros(len(data), dtype=bool))
    idx = rng.choice(gest, cfg.partials)
    p = data.points[idx, :, :2] - data.points[idx, :1, :2]
    axis = p[:, [5, 9, 13, 17]].mean(axis=1)
    base = np.arctan2(axis[:, 1], axis[:, 0])
    phi = base + np.deg2rad(rng.uniform(-1, 1, len(idx)) * cfg.partial_max_angle_deg)
    u = np.stack([np.cos(phi), np.sin(phi)], axis=1)            # toward the cut-off side
    along = np.einsum("nkd,nd->nk", p, u)
    lo, hi = along.min(axis=1), along.max(axis=1)
    cut = lo + rng.uniform(*cfg.partial_keep, len(idx)) * (hi - lo)
    over = np.maximum(along - cut[:, None], 0.0)
    p = p - over[..., None] * u[:, None, :]
    pts = np.concatenate([p, np.full((len(idx), 21, 1), np.nan)], axis=2)
    orig = [f"partial({data.labels[i]})" for i in idx]
    out = _negatives(pts, data, idx, PARTIAL_SOURCE, orig)
    return LandmarkSet(out.points, out.labels, out.source, out.group, out.split,
                       data.aspect_known[idx], out.orig_label)


def hard_negatives(data: LandmarkSet, cfg: NegativeConfig, rng: np.random.Generator) -> LandmarkSet:
    """Transitions and partial hands of `data` (the training rows), all labelled `none`."""
    return LandmarkSet.concat([transitions(data, cfg, rng), partial_hands(data, cfg, rng)])
