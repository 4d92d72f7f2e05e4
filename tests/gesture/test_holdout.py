"""Held-out figures by person: folds never split a person, training never sees the test fold."""

import numpy as np
import pytest

from gesture.datasets import RELAXED_FILE, LandmarkSet, read_landmark_csv, read_shared_data
from gesture.holdout import person_folds, rotated_rows
from gesture.training import WEBCAM_FILE, TrainConfig, train
from tests.gesture.helpers import GESTURE_DATA


@pytest.fixture(scope="module")
def data():
    return read_shared_data(GESTURE_DATA)[0]


def test_no_person_is_in_two_folds_and_rows_without_ids_are_never_scored(data):
    fold = person_folds(data, k=5, seed=0)
    scored = fold >= 0
    for g in np.unique(data.group[scored]):
        assert len(np.unique(fold[scored & (data.group == g)])) == 1, g
    kz = data.source == WEBCAM_FILE
    assert sorted(len(np.unique(data.group[kz & (fold == f)])) for f in range(5)) == [1] * 5
    assert np.all(fold[data.source == "hagrid_landmarks_train.csv"] == -1)
    hg = data.source == "hagrid512_landmarks_trainval.csv"
    assert np.all(fold[hg & (data.split != "val")] == -1)
    assert np.all(fold[hg & (data.split == "val")] >= 0)
    rel = data.source == RELAXED_FILE
    counts = np.bincount(fold[rel], minlength=5)
    assert counts.sum() == 229 and counts.min() >= 30  # 140 users spread over the folds


def test_rotated_rows_are_hands_turned_away_from_image_up():
    d = read_landmark_csv(GESTURE_DATA / "hagrid512_landmarks_trainval.csv")
    up = d.points[~rotated_rows(d.points)]
    assert len(up) > 0.8 * len(d)  # HaGRID's hands are upright
    p = up[:50] - up[:50, :1]
    for deg, expect in ((0, False), (90, True), (180, True)):
        a = np.deg2rad(deg)
        r = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
        turned = p @ r.T
        assert np.mean(rotated_rows(turned) == expect) > 0.8, deg


def test_training_never_sees_the_excluded_rows_nor_makes_negatives_from_them():
    webcam = read_landmark_csv(GESTURE_DATA / "kazuhito_format_keypoints.csv")
    rel = read_landmark_csv(GESTURE_DATA / RELAXED_FILE)
    d = LandmarkSet.concat([webcam.subset(np.arange(0, len(webcam), 5)), rel])
    test = d.group == "Kazuhito Takahashi"
    val = np.zeros(len(d), dtype=bool)
    val[np.flatnonzero(~test)[::7]] = True
    cfg = TrainConfig(epochs=1, drop_disputed=False)
    _, m = train(d, val, cfg, exclude=test)
    assert m["train_rows"] == int((~val & ~test).sum())
    # transitions are made per person: Kazuhito's (five/one/fist) pairs are gone with him
    _, m_all = train(d, val, cfg)
    assert m["hard_negatives"]["synthetic:transition"] < m_all["hard_negatives"][
        "synthetic:transition"]


def test_threshold_curve_trades_relaxed_hands_for_gestures(data):
    from gesture.datasets import CLASSES
    from gesture.holdout import threshold_curve

    done = person_folds(data) >= 0
    y = data.label_idx()
    sure = np.eye(len(CLASSES))[y]
    for row in threshold_curve(data, sure, done):       # p = 1 for the right class: all right
        assert all(row[k] == 1.0 for k in row if k != "threshold"), row
    # every row 0.6 on its own class, 0.4 on a wrong gesture (none: on "one"; else on "none")
    loose = np.full((len(y), len(CLASSES)), 0.0)
    loose[np.arange(len(y)), y] = 0.6
    loose[np.arange(len(y)), np.where(y == 0, 1, 0)] = 0.4
    curve = {r["threshold"]: r for r in threshold_curve(data, loose, done, grid=(0.5, 0.7))}
    assert curve[0.5]["thumbs_up_kept"] == 1.0 and curve[0.5]["relaxed_rejected"] == 1.0
    assert curve[0.7]["thumbs_up_kept"] == 0.0 and curve[0.7]["relaxed_rejected"] == 1.0
    assert curve[0.7]["webcam_rotated"] == pytest.approx(
        np.mean(data.labels[done & (data.source == WEBCAM_FILE) & rotated_rows(data.points)]
                == "none"), abs=1e-4)
