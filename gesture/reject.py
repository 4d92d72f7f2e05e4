"""The reject decision: per-class confidence thresholds chosen on validation data.

A hand is read as gesture k when k is the most probable class *and* its calibrated probability
is at least `thresholds[k]`; otherwise it is `none` (rejected). Thresholds are chosen per class on
validation rows (never on rows that are scored afterwards): among the rows whose most probable
class is k, the threshold minimizes

    false_accept_cost x (rows accepted as k that are not k) + (rows of k rejected)

over a grid in [`floor`, `ceiling`], ties going to the lowest threshold. A false accept (a relaxed
hand, a fist, another gesture read as k) is an unwanted command, a miss only makes the operator
hold the gesture a little longer, hence false_accept_cost > 1 (default 3). The ceiling keeps a
class with few validation rows from being shut off.

`raise_to_reject` then lifts every gesture threshold to the lowest common floor at which a given
share of the validation rows of one kind of negative (the relaxed hands) is rejected: those are
the hands an operator shows most, and with the cost rule alone the few of them in a validation
split hardly moved the thresholds.

`fa_miss_curve` reports the trade-off on any labelled rows: for a sweep of one common threshold,
the false-accept rate (negatives read as any gesture) against the miss rate (gesture rows not read
as their gesture), plus the point the per-class thresholds reach.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gesture.datasets import CLASSES

NONE = CLASSES.index("none")


@dataclass(frozen=True)
class RejectRule:
    """thresholds: per class in CLASSES order (the `none` entry is unused, 0)."""

    thresholds: tuple[float, ...] = (0.0,) * len(CLASSES)

    def decide(self, probs: np.ndarray) -> np.ndarray:
        """(N,) class indices of (N, n_classes) probabilities after the reject rule."""
        probs = np.asarray(probs)
        k = np.argmax(probs, axis=1)
        p = probs[np.arange(len(k)), k]
        ok = (k == NONE) | (p >= np.asarray(self.thresholds)[k])
        return np.where(ok, k, NONE)

    def to_json(self) -> dict:
        return {c: round(float(t), 4) for c, t in zip(CLASSES, self.thresholds, strict=True)}

    @classmethod
    def from_json(cls, obj: dict | None) -> RejectRule:
        if not obj:
            return cls()
        return cls(tuple(float(obj.get(c, 0.0)) for c in CLASSES))


def fit_thresholds(probs: np.ndarray, y: np.ndarray, false_accept_cost: float = 3.0,
                   floor: float = 0.5, ceiling: float = 0.97) -> RejectRule:
    """Per-class thresholds on validation probabilities `probs` (N, C) with true labels `y`."""
    probs, y = np.asarray(probs), np.asarray(y)
    k = np.argmax(probs, axis=1)
    p = probs[np.arange(len(k)), k]
    grid = np.round(np.arange(floor, ceiling + 1e-9, 0.01), 4)
    out = [0.0] * len(CLASSES)
    for c in range(len(CLASSES)):
        if c == NONE:
            continue
        m = k == c
        right, conf = y[m] == c, p[m]
        cost = [false_accept_cost * np.sum(~right & (conf >= t)) + np.sum(right & (conf < t))
                for t in grid]
        out[c] = float(grid[int(np.argmin(cost))])
    return RejectRule(tuple(out))


def raise_to_reject(neg_probs: np.ndarray, rule: RejectRule, target: float,
                    ceiling: float = 0.97, step: float = 0.01) -> RejectRule:
    """`rule` with every gesture threshold raised to at least the lowest floor f (a multiple of
    `step`, at most `ceiling`) at which `target` of the negative rows `neg_probs` (N, C) are
    rejected; `rule` itself when it already rejects that many (or there are no rows)."""
    neg_probs = np.asarray(neg_probs)
    th = np.asarray(rule.thresholds, dtype=np.float64)
    if not len(neg_probs):
        return rule

    def lifted(f: float) -> RejectRule:
        return RejectRule(tuple(0.0 if c == NONE else float(max(th[c], f))
                                for c in range(len(CLASSES))))

    floor = 0.0
    while np.mean(lifted(floor).decide(neg_probs) == NONE) < target and floor < ceiling:
        floor = min(round(floor + step, 6), ceiling)
    return rule if floor == 0.0 else lifted(floor)


def accept_rates(pred: np.ndarray, y: np.ndarray) -> dict:
    """false_accept: share of negative rows read as a gesture; miss: share of gesture rows not
    read as their own gesture; wrong_gesture: share of gesture rows read as another gesture."""
    pred, y = np.asarray(pred), np.asarray(y)
    neg, pos = y == NONE, y != NONE
    return {"false_accept": float(np.mean(pred[neg] != NONE)) if neg.any() else None,
            "miss": float(np.mean(pred[pos] != y[pos])) if pos.any() else None,
            "wrong_gesture": float(np.mean((pred[pos] != y[pos]) & (pred[pos] != NONE)))
            if pos.any() else None,
            "n_negative": int(neg.sum()), "n_gesture": int(pos.sum())}


def fa_miss_curve(probs: np.ndarray, y: np.ndarray, rule: RejectRule | None = None,
                  grid: np.ndarray | None = None) -> dict:
    """{"common": [{threshold, false_accept, miss, ...}], "per_class": {...}} (see module)."""
    grid = np.round(np.arange(0.0, 1.0, 0.05), 2) if grid is None else grid
    rows = []
    for t in grid:
        r = RejectRule(tuple(0.0 if c == NONE else float(t) for c in range(len(CLASSES))))
        rows.append({"threshold": float(t), **accept_rates(r.decide(probs), y)})
    out: dict = {"common": rows}
    if rule is not None:
        out["per_class"] = {"thresholds": rule.to_json(), **accept_rates(rule.decide(probs), y)}
    return out
