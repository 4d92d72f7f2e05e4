"""The data-conflict measures: relaxed hands that are open hands, and their separability."""

import numpy as np

from gesture.conflicts import index_pinky_angle_deg, open_relaxed_hands, separability
from gesture.datasets import RELAXED_FILE, LandmarkSet
from gesture.synthetic_hands import NONE_POSES, POSES, pose_points_m

KZ = "kazuhito_format_keypoints.csv"


def _points(pose, n: int, rng: np.random.Generator) -> np.ndarray:
    p = pose_points_m(pose) * np.array([1.0, -1.0, 1.0])  # fingers up in the image (v down)
    return p[None] + rng.normal(0, 0.002, (n, 21, 3))


def _set(points, labels, source, group, orig=None) -> LandmarkSet:
    n = len(points)
    return LandmarkSet(np.asarray(points), np.asarray(labels), np.asarray(source),
                       np.asarray(group), np.full(n, ""), np.ones(n, dtype=bool),
                       np.asarray(orig if orig is not None else [""] * n))


def test_relaxed_open_hands_are_counted_by_their_fingers_only():
    rng = np.random.default_rng(0)
    five, fist, one = (_points(POSES["five"], 3, rng), _points(NONE_POSES[0], 2, rng),
                       _points(POSES["one"], 2, rng))
    palm = _points(POSES["five"], 5, rng)
    pts = np.concatenate([five, fist, one, palm])
    n_rel = 7
    data = _set(pts, ["none"] * n_rel + ["five"] * 5, [RELAXED_FILE] * n_rel + ["h.csv"] * 5,
                [f"u{i}" for i in range(12)], [""] * n_rel + ["palm"] * 5)
    out = open_relaxed_hands(data)
    assert out["n_relaxed"] == 7 and out["four_fingers_extended"] == 3
    assert out["rows_spread"] == [i for i in out["rows_spread"] if i < 3]
    assert out["palm_spread_min_deg"] > 5.0


def test_index_pinky_angle_of_a_spread_and_a_closed_hand():
    rng = np.random.default_rng(1)
    spread = index_pinky_angle_deg(_points(POSES["five"], 1, rng))[0]
    closed = index_pinky_angle_deg(_points(POSES["one"], 1, rng))[0]
    assert spread > 10.0 and np.isfinite(closed)


def _two_kinds(relaxed_pose, rng) -> LandmarkSet:
    rel = _points(relaxed_pose, 60, rng)
    five = _points(POSES["five"], 60, rng)
    return _set(np.concatenate([rel, five]), ["none"] * 60 + ["five"] * 60,
                [RELAXED_FILE] * 60 + [KZ] * 60, [f"u{i % 15}" for i in range(60)] + ["A"] * 60)


def test_separability_tells_fists_from_fives_but_not_fives_from_fives():
    rng = np.random.default_rng(2)
    easy = separability(_two_kinds(NONE_POSES[0], rng), epochs=8)
    same = separability(_two_kinds(POSES["five"], rng), epochs=8)
    assert easy["auc"] > 0.95 and same["auc"] < 0.8
    kept_easy = [g["fives_kept"] for g in easy["levels"]["0.95"].values()]
    kept_same = [g["fives_kept"] for g in same["levels"]["0.95"].values()]
    assert min(kept_easy) > 0.9 and max(kept_same) < 0.5
