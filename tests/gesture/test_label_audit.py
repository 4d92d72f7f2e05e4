"""The label audit: finger states from geometry, and the rows it disputes in the real data."""

import numpy as np
import pytest

from gesture.datasets import read_landmark_csv, read_shared_data
from gesture.label_audit import disputed_rows, finger_states
from gesture.synthetic_hands import NONE_POSES, POSES, pose_points_m
from tests.gesture.helpers import GESTURE_DATA

KZ = "kazuhito_format_keypoints.csv"


def _hand(gesture: str) -> np.ndarray:
    return pose_points_m(POSES[gesture] if gesture != "none" else NONE_POSES[0])[None]


@pytest.mark.parametrize(("gesture", "extended"), [
    ("five", [1, 1, 1, 1]), ("four", [1, 1, 1, 1]), ("one", [1, 0, 0, 0]),
    ("two", [1, 1, 0, 0]), ("rock", [1, 0, 0, 1]), ("none", [0, 0, 0, 0])])
def test_finger_states_of_kinematic_hands(gesture, extended):
    ext, fold = finger_states(_hand(gesture))
    assert ext[0].astype(int).tolist() == extended
    assert not np.any(ext[0] & fold[0])


def test_finger_states_ignore_rotation_scale_mirror_and_position():
    p = np.concatenate([_hand(g) for g in ("five", "one", "two", "rock", "none")])
    ext, fold = finger_states(p)
    th = np.deg2rad(137.0)
    rot = np.array([[np.cos(th), -np.sin(th), 0], [np.sin(th), np.cos(th), 0], [0, 0, 1]])
    q = (p @ rot.T) * np.array([-3.7, 3.7, 3.7]) + np.array([250.0, -40.0, 0.0])
    ext2, fold2 = finger_states(q)
    assert np.array_equal(ext, ext2) and np.array_equal(fold, fold2)


def test_a_finger_aimed_at_the_camera_is_neither_extended_nor_folded():
    """Seen along its length a straight index projects to a stub: the audit must not call such a
    pointer a fist, or a fist a pointer; that 2-D ambiguity is the model's to learn."""
    p = _hand("one")[0].copy()
    p[6:9, 2] = p[5, 2] + np.array([0.042, 0.067, 0.088])   # index straight toward the camera
    p[6:9, :2] = p[5, :2] + np.array([[0.002, 0.003], [0.003, 0.005], [0.004, 0.007]])
    ext, fold = finger_states(p[None])
    assert not ext[0, 0] and not fold[0, 0]
    assert not disputed_rows(p[None], np.array(["one"]))[0]
    assert not disputed_rows(p[None], np.array(["none"]), np.array(["Close"]))[0]


def test_rules_follow_the_labels():
    five, fist = _hand("five"), _hand("none")
    pts = np.concatenate([five, five, five, five, fist, fist, fist])
    labels = np.array(["five", "none", "none", "one", "five", "thumbs up", "okay"])
    orig = np.array(["palm", "Close", "stop", "Pointer", "Open", "like", "ok"])
    got = disputed_rows(pts, labels, orig).tolist()
    # an open hand: fine as five; disputed as a fist; not as `stop` (not a fist); disputed as one;
    # a fist: disputed as five; fine as thumbs up (no finger extended); okay is never disputed
    assert got == [False, True, False, True, True, False, False]


def test_real_data_few_rows_disputed_and_the_known_mislabelled_ones_among_them():
    data, _ = read_shared_data(GESTURE_DATA)
    d = disputed_rows(data.points, data.labels, data.orig_label)
    for src in np.unique(data.source):
        m = data.source == src
        assert d[m].mean() < 0.01, src
    kz = np.flatnonzero(data.source == KZ)
    lines = set((kz[d[kz]] - kz[0] + 2).tolist())  # file line numbers (header is line 1)
    # inspected by drawing them: open hands saved as `Close` / `Pointer` while changing pose
    assert {1798, 1949, 2488, 2815, 3665, 3666, 3667, 3669, 3670} <= lines
    # the audit decides nothing for okay / three / four
    assert not np.any(d & np.isin(data.labels, ["okay", "three", "four"]))


def test_no_held_out_hagrid_person_row_is_disputed():
    hg = read_landmark_csv(GESTURE_DATA / "hagrid512_landmarks_trainval.csv")
    val = hg.split == "val"
    assert not disputed_rows(hg.points, hg.labels, hg.orig_label)[val].any()
