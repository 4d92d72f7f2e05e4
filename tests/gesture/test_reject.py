"""The reject decision: per-class thresholds chosen on validation data, the false-accept curve."""

import numpy as np

from gesture.datasets import CLASSES
from gesture.reject import NONE, RejectRule, accept_rates, fa_miss_curve, fit_thresholds

ONE, FIVE = CLASSES.index("one"), CLASSES.index("five")


def _probs(k: np.ndarray, p: np.ndarray) -> np.ndarray:
    out = np.full((len(k), len(CLASSES)), 0.0)
    out[np.arange(len(k)), k] = p
    rest = (1 - p) / (len(CLASSES) - 1)
    out += rest[:, None] * (out == 0)
    return out


def test_a_gesture_below_its_threshold_is_rejected():
    rule = RejectRule(tuple(0.8 if c == "one" else 0.0 for c in CLASSES))
    probs = _probs(np.array([ONE, ONE, FIVE, NONE]), np.array([0.79, 0.81, 0.3, 0.9]))
    assert rule.decide(probs).tolist() == [NONE, ONE, FIVE, NONE]
    assert RejectRule.from_json(rule.to_json()) == rule


def test_thresholds_shut_out_the_confident_negatives_of_validation_and_keep_the_gestures():
    rng = np.random.default_rng(0)
    # `one` rows read at 0.9-1.0; negatives read as `one` at 0.6-0.8; `five` rows all right
    k = np.r_[np.full(50, ONE), np.full(20, ONE), np.full(30, FIVE)]
    p = np.r_[rng.uniform(0.9, 1.0, 50), rng.uniform(0.6, 0.8, 20), rng.uniform(0.5, 1.0, 30)]
    y = np.r_[np.full(50, ONE), np.full(20, NONE), np.full(30, FIVE)]
    rule = fit_thresholds(_probs(k, p), y)
    t = dict(zip(CLASSES, rule.thresholds, strict=True))
    assert p[50:70].max() < t["one"] <= p[:50].min() and t["five"] == 0.5
    rates = accept_rates(rule.decide(_probs(k, p)), y)
    assert rates["false_accept"] == 0.0 and rates["miss"] == 0.0
    # without the rule every negative is accepted as `one`
    assert accept_rates(np.argmax(_probs(k, p), axis=1), y)["false_accept"] == 1.0


def test_false_accepts_cost_more_than_misses():
    # 10 right `one` rows and 5 negatives at the same confidence: rejecting all costs 10 misses,
    # accepting costs 5 x 3 = 15, so the rule rejects them
    k = np.full(15, ONE)
    p = np.full(15, 0.7)
    y = np.r_[np.full(10, ONE), np.full(5, NONE)]
    assert fit_thresholds(_probs(k, p), y).thresholds[ONE] > 0.7
    assert fit_thresholds(_probs(k, p), y, false_accept_cost=1.0).thresholds[ONE] <= 0.7


def test_curve_trades_false_accepts_for_misses():
    rng = np.random.default_rng(1)
    k = rng.integers(0, len(CLASSES), 500)
    p = rng.uniform(0.2, 1.0, 500)
    y = np.where(rng.random(500) < p, k, NONE)
    curve = fa_miss_curve(_probs(k, p), y, fit_thresholds(_probs(k, p), y))
    fa = [r["false_accept"] for r in curve["common"]]
    miss = [r["miss"] for r in curve["common"]]
    assert fa == sorted(fa, reverse=True) and miss == sorted(miss)
    assert fa[-1] < fa[0] and miss[-1] > miss[0]
    assert set(curve["per_class"]) >= {"thresholds", "false_accept", "miss"}


def test_thresholds_are_lifted_until_the_relaxed_hands_are_rejected():
    from gesture.reject import raise_to_reject

    # 100 relaxed hands read as five with p = 0.50 .. 0.99
    p = np.linspace(0.50, 0.99, 100)
    neg = _probs(np.full(100, FIVE), p)
    rule = RejectRule(tuple(0.0 if c == "none" else 0.6 if c == "one" else 0.5 for c in CLASSES))
    out = raise_to_reject(neg, rule, target=0.9, ceiling=0.97)
    rejected = np.mean(out.decide(neg) == NONE)
    assert rejected >= 0.9
    # the lowest such floor: one step lower rejects fewer than 90 %
    floor = out.thresholds[FIVE]
    lower = RejectRule(tuple(0.0 if c == NONE else max(rule.thresholds[c], floor - 0.01)
                             for c in range(len(CLASSES))))
    assert np.mean(lower.decide(neg) == NONE) < 0.9
    assert all(out.thresholds[c] == max(rule.thresholds[c], floor)
               for c in range(len(CLASSES)) if c != NONE) and out.thresholds[NONE] == 0.0
    # never above the ceiling, and unchanged when already enough are rejected or no rows
    assert max(raise_to_reject(neg, rule, target=1.0, ceiling=0.9).thresholds) == 0.9
    assert raise_to_reject(neg, rule, target=0.0) is rule
    assert raise_to_reject(neg[:0], rule, target=0.9) is rule
