"""Evaluation streams from real rows: relaxed hands with real gestures spliced in, webcam jitter,
replayed through the committed classifier and the command recognizer."""

import numpy as np
import pytest

from gesture.classifier import GestureClassifier
from gesture.commands import Command
from gesture.datasets import read_landmark_csv
from gesture.streams import (
    FRAME_PX,
    Splice,
    Stream,
    StreamConfig,
    evaluate_streams,
    make_stream,
    replay,
    score_stream,
)
from tests.gesture.helpers import GESTURE_DATA


@pytest.fixture(scope="module")
def rows():
    rel = read_landmark_csv(GESTURE_DATA / "hagrid_no_gesture_train.csv")
    g = read_landmark_csv(GESTURE_DATA / "hagrid512_landmarks_trainval.csv")
    return rel, g.subset(g.labels != "none")


def test_stream_is_a_30fps_webcam_sequence_of_real_hands(rows):
    rel, g = rows
    s = make_stream(rel.points, g.points, g.labels, StreamConfig(), np.random.default_rng(0), 60)
    dt = np.diff(s.t_s)
    assert np.allclose(dt, 1 / 30)
    assert 60 * 1.2 < s.t_s[-1] < 60 * 4.5
    assert 0.95 < s.present.mean() < 1.0  # a few tracking drop-outs
    p = s.points_px[s.present]
    assert p[..., 0].min() > 0 and p[..., 0].max() < FRAME_PX[0]
    assert 20 <= len(s.splices) <= 20 and all(sp.t1_s > sp.t0_s + 1.5 for sp in s.splices)
    # frame-to-frame jitter: small against the hand, never zero
    step = np.linalg.norm(np.diff(p[:200, :, :2], axis=0), axis=2).mean(axis=1)
    assert 0.2 < np.median(step) < 5.0


def test_score_counts_a_splices_command_once_and_everything_else_as_false():
    t = np.arange(0, 20, 1 / 30)
    s = Stream(t, np.zeros((len(t), 21, 3)), np.ones(len(t), dtype=bool),
               (Splice("thumbs up", 5.0, 7.0), Splice("five", 12.0, 14.0)), 16.0)

    def c(kind, t_s):
        return Command(kind, t_s, None, None, None, None)

    cmds = [c("takeoff", 6.5), c("takeoff", 7.2), c("pen", 8.0), c("draw", 10.0),
            c("pen_up", 10.5), c("hand_lost", 11.0), c("erase", 13.0)]
    sc = score_stream(s, cmds)
    assert sc.intended == 1 and sc.right == 1
    assert sc.false_commands == {"thumbs up->takeoff": 1, "relaxed->draw": 1, "five->erase": 1}
    js = sc.to_json()
    assert js["n_false"] == 3 and js["false_per_relaxed_min"] == pytest.approx(3 / (16 / 60))


def test_committed_model_takes_the_spliced_commands_and_ignores_relaxed_hands(rows):
    """Relaxed hands of HaGRIDv2 users, most of them also trained on (held-out figures: the
    metadata's metrics_holdout_by_person); here: the pipeline works end to end."""
    rel, g = rows
    clf = GestureClassifier.load_default()
    out = evaluate_streams(clf, rel.points, g.points, g.labels, minutes=3.0, seed=1)
    sp, rx = out["spliced"].to_json(), out["relaxed"].to_json()
    assert sp["intended_commands"] >= 10
    assert sp["right_commands"] >= 0.9 * sp["intended_commands"]
    assert rx["intended_commands"] == 0 and rx["minutes"] > 2.5
    assert rx["n_false"] <= 1


def test_replay_feeds_the_recognizer_the_frames_without_a_hand(rows):
    rel, g = rows
    cfg = StreamConfig(dropout_p=0.0)
    s = make_stream(rel.points[:5], g.points[:0], g.labels[:0], cfg, np.random.default_rng(2), 5)
    present = s.present.copy()
    present[30:60] = False  # 1 s without a hand: more than hand_lost.after_s (0.4 s)
    cmds = replay(Stream(s.t_s, s.points_px, present, s.splices, s.relaxed_s),
                  GestureClassifier.load_default())
    lost = [c.t_s for c in cmds if c.kind == "hand_lost"]
    assert len(lost) == 1 and s.t_s[30] + 0.35 < lost[0] < s.t_s[60]
