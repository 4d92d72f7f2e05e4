"""Hard negatives made from real rows: transitions between two gestures of one person, partial
hands cut by an image border."""

import numpy as np
import pytest

from gesture.datasets import read_landmark_csv
from gesture.features import canonical_points, features_from_points
from gesture.hard_negatives import (
    PARTIAL_SOURCE,
    TRANSITION_SOURCE,
    NegativeConfig,
    partial_hands,
    pose,
    render,
    transitions,
)
from tests.gesture.helpers import GESTURE_DATA


@pytest.fixture(scope="module")
def webcam():
    d = read_landmark_csv(GESTURE_DATA / "kazuhito_format_keypoints.csv")
    return d.subset(np.arange(0, len(d), 7))


def test_pose_and_render_give_back_the_real_hand(webcam):
    canon, ang, scale, mirrored = pose(webcam.points)
    back = render(canon, ang, scale)
    q = webcam.points[..., :2] - webcam.points[:, :1, :2]
    q = np.where(mirrored[:, None, None], q * np.array([-1.0, 1.0]), q)
    assert np.abs(back[..., :2] - q).max() < 1e-9
    # the features (which undo mirroring) see the same hand
    assert np.abs(features_from_points(back) - features_from_points(webcam.points)).max() < 1e-5


def test_transitions_lie_between_two_gestures_of_one_person(webcam):
    cfg = NegativeConfig(transitions_per_person=50)
    neg = transitions(webcam, cfg, np.random.default_rng(0))
    assert len(neg) >= 50 and set(neg.labels) == {"none"}
    assert set(neg.source) == {TRANSITION_SOURCE}
    assert set(neg.group) <= set(webcam.group)
    c_neg = canonical_points(neg.points)[0][..., :2]
    c_all = canonical_points(webcam.points)[0][..., :2]
    for i in range(0, len(neg), 25):
        a, b = neg.orig_label[i][len("transition("):-1].split(">")
        assert a != b
        same = webcam.group == neg.group[i]
        # nearer to some hand of each of the two gestures than those are to each other's class
        da = np.linalg.norm(c_all[same & (webcam.labels == a)] - c_neg[i], axis=2).mean(axis=1)
        db = np.linalg.norm(c_all[same & (webcam.labels == b)] - c_neg[i], axis=2).mean(axis=1)
        assert da.min() > 0.05 and db.min() > 0.05  # not a copy of either end
        assert da.min() < 1.2 and db.min() < 1.2


def test_partial_hands_are_cut_along_a_line_across_the_fingers(webcam):
    neg = partial_hands(webcam, NegativeConfig(partials=200), np.random.default_rng(1))
    assert len(neg) == 200 and set(neg.labels) == {"none"} and set(neg.source) == {PARTIAL_SOURCE}
    assert not set(np.char.replace(neg.orig_label.astype(str), "partial(", "")) & {"none)"}
    p = neg.points[..., :2] - neg.points[:, :1, :2]
    tip_len = np.linalg.norm(p[:, [8, 12, 16, 20]], axis=2).max(axis=1)
    wrist_mcp = np.linalg.norm(p[:, [5, 9, 13, 17]], axis=2).max(axis=1)
    # fingers shortened: the longest fingertip reach is well below a whole hand's
    full = webcam.points[..., :2] - webcam.points[:, :1, :2]
    full_reach = np.median(np.linalg.norm(full[:, [8, 12, 16, 20]], axis=2).max(axis=1)
                           / np.linalg.norm(full[:, [5, 9, 13, 17]], axis=2).max(axis=1))
    assert np.median(tip_len / wrist_mcp) < 0.85 * full_reach
    # several landmarks sit on one straight border line
    on_line = 0
    for q in p[:50]:
        d = q[None] - q[:, None]
        on_line += np.any(np.sum(np.abs(np.cross(d[8], d)) < 1e-6) >= 4)
    assert on_line >= 40
