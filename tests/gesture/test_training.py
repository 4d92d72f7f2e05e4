"""Training pieces: augmentation properties, the label-smoothed loss option, leave-one-out."""

import numpy as np
import pytest

from gesture.cross_validation import leave_one_out, leave_one_out_units, webcam_blocks
from gesture.datasets import LandmarkSet, read_landmark_csv
from gesture.training import (
    WEBCAM_FILE,
    TrainConfig,
    augment,
    sample_weights,
    train,
    validation_mask,
)
from tests.gesture.helpers import GESTURE_DATA


@pytest.fixture(scope="module")
def webcam():
    return read_landmark_csv(GESTURE_DATA / "kazuhito_format_keypoints.csv")


def _palm_aspect(p: np.ndarray) -> np.ndarray:
    """Width (index MCP - pinky MCP) over length (wrist - middle MCP): shape, not size or angle."""
    return (np.linalg.norm(p[:, 5, :2] - p[:, 17, :2], axis=1)
            / np.linalg.norm(p[:, 9, :2] - p[:, 0, :2], axis=1))


def test_foreshortening_changes_2d_hand_shapes_only_when_asked(webcam):
    pts = webcam.points[:400]
    quiet = dict(jitter_palm=0.0, aspect_unknown=0.0, aspect_known=0.0, tilt_deg=0.0)
    known = np.ones(len(pts), dtype=bool)
    base = augment(pts, known, TrainConfig(**quiet), np.random.default_rng(1))
    fore = augment(pts, known, TrainConfig(**quiet, foreshorten_deg=60.0),
                   np.random.default_rng(1))
    r0 = _palm_aspect(pts)
    # without it only rotation, scale and mirroring: the palm keeps its shape
    np.testing.assert_allclose(_palm_aspect(base), r0, rtol=1e-9)
    ratio = _palm_aspect(fore) / r0
    assert np.std(np.log(ratio)) > 0.05
    assert np.all(np.isnan(fore[..., 2]))  # 2-D rows stay 2-D
    np.testing.assert_allclose(fore[:, 0, :2], 0.0, atol=1e-12)  # wrist stays the origin


def test_foreshortening_leaves_rows_with_z_alone():
    rng = np.random.default_rng(3)
    pts = rng.normal(0, 50, (50, 21, 3))
    quiet = dict(jitter_palm=0.0, aspect_known=0.0, aspect_unknown=0.0, tilt_deg=0.0,
                 drop_z_p=0.0)
    known = np.ones(50, dtype=bool)
    a = augment(pts, known, TrainConfig(**quiet), np.random.default_rng(5))
    b = augment(pts, known, TrainConfig(**quiet, foreshorten_deg=60.0), np.random.default_rng(5))
    # same shapes up to a similarity (the random streams differ): compare scale-free distances
    def shape(p):
        d = np.linalg.norm(p[:, :, None, :] - p[:, None, :, :], axis=3)
        return d / d.max(axis=(1, 2), keepdims=True)
    np.testing.assert_allclose(shape(a), shape(b), atol=1e-9)


def test_units_are_each_webcam_author_and_the_hagrid_train_file():
    data = LandmarkSet.concat([read_landmark_csv(GESTURE_DATA / n) for n in (
        "kazuhito_format_keypoints.csv", "hagrid_landmarks_train.csv")])
    units = dict(leave_one_out_units(data))
    assert len(units) == 6 and "source:hagrid_landmarks_train.csv" in units
    assert units["author:Kazuhito Takahashi"].sum() == 4450
    total = sum(m.astype(int) for m in units.values())
    assert np.all(total == 1)  # every row in exactly one unit


def test_leave_one_out_never_trains_on_the_unit_it_measures():
    """Two webcam authors, each with one gesture only: left out, an author's gesture is never
    seen, so the unit is (nearly) all wrong; in training, it is learnt."""
    data = read_landmark_csv(GESTURE_DATA / "kazuhito_format_keypoints.csv")
    keep = np.isin(data.group, ["Federico Ribaldi", "Nikita Kiselov (kinivi)"])
    data = data.subset(keep)
    cfg = TrainConfig(epochs=3, hidden=(32, 16))
    units = [("fed", data.group == "Federico Ribaldi")]
    out = leave_one_out(data, cfg, units=units)["fed"]
    assert out["n"] == int(units[0][1].sum()) == 481
    assert out["accuracy"] < 0.05
    assert sum(out["errors"].values()) == round((1 - out["accuracy"]) * out["n"])
    assert all(k.startswith("two->") for k in out["errors"])


def test_hagrid512_validation_is_hagrids_own_user_disjoint_val_split():
    data = read_landmark_csv(GESTURE_DATA / "hagrid512_landmarks_trainval.csv")
    v1 = validation_mask(data, np.random.default_rng(0))
    assert v1.sum() == 84 and set(data.split[v1]) == {"val"}
    assert not set(data.group[v1]) & set(data.group[~v1])


@pytest.mark.slow
def test_a_person_fold_recomputes_the_recorded_figures():
    """One training (1-3 min on one core) without person fold 4 (a webcam author and a fifth of
    HaGRID's val and relaxed-hand users), then its relaxed-hand streams: the committed model's
    metrics_holdout_by_person record for that fold comes back (seeded end to end)."""
    from gesture.classifier import GestureClassifier
    from gesture.datasets import read_shared_data
    from gesture.holdout import holdout_by_person

    data, _ = read_shared_data(GESTURE_DATA)
    meta = GestureClassifier.load_default().metadata
    cfg = TrainConfig.from_json(meta["config"])
    got = holdout_by_person(data, cfg, folds=[4])["per_fold"]["4"]
    rec = meta["metrics_holdout_by_person"]["per_fold"]["4"]
    assert got["test_rows"] == rec["test_rows"]
    assert got["thresholds"] == rec["thresholds"]
    for kind in ("relaxed", "spliced"):
        assert got["streams"][kind]["n_false"] == rec["streams"][kind]["n_false"]
        assert got["streams"][kind]["right_commands"] == pytest.approx(
            rec["streams"][kind]["right_commands"], abs=2)


def test_inverted_rows_are_turned_upside_down_and_small_rot_rows_stay_upright():
    data = read_landmark_csv(GESTURE_DATA / "hagrid512_landmarks_trainval.csv")
    up = data.subset(data.labels == "thumbs up")
    n = len(up)
    cfg = TrainConfig(jitter_palm=0.0, tilt_deg=0.0, aspect_known=0.0, inverted_range_deg=60.0,
                      small_rot_deg=25.0)
    small = np.r_[np.ones(n, dtype=bool), np.zeros(n, dtype=bool)]
    pts = np.concatenate([up.points, up.points])
    aug = augment(pts, np.ones(2 * n, dtype=bool), cfg, np.random.default_rng(2), small, ~small)

    def thumb_angle_deg(p):  # 0 = thumb (2 -> 4) pointing up in the image (v down), 180 = down
        v = p[:, 4, :2] - p[:, 2, :2]
        return np.degrees(np.arctan2(np.abs(v[:, 0]), -v[:, 1]))

    before, after = thumb_angle_deg(pts), thumb_angle_deg(aug)
    assert np.median(before) < 30  # HaGRID's thumbs up point up
    assert np.all(after[:n] < before[:n] + 25.01)
    assert np.all(after[n:] > 180 - 60 - before[n:] - 0.01)
    assert np.median(after[n:]) > 120


def test_blocked_folds_score_every_webcam_row_once_and_keep_its_neighbours_out(webcam):
    other = read_landmark_csv(GESTURE_DATA / "hagrid512_landmarks_trainval.csv")
    data = LandmarkSet.concat([other, webcam])
    folds = webcam_blocks(data, k=5, buffer_rows=15)
    tested = np.sum([t for t, _ in folds], axis=0)
    assert np.array_equal(tested, (data.source == WEBCAM_FILE).astype(int))
    for test, out in folds:
        assert np.all(out[test]) and not np.any(out & (data.source != WEBCAM_FILE))
        for author in np.unique(data.group[test]):
            for lab in np.unique(data.labels[test & (data.group == author)]):
                run = np.flatnonzero((data.group == author) & (data.labels == lab)
                                     & (data.source == WEBCAM_FILE))
                pos = np.flatnonzero(test[run])
                assert np.all(np.diff(pos) == 1)  # one contiguous block of the run
                lo, hi = max(0, pos[0] - 15), min(len(run), pos[-1] + 16)
                assert np.array_equal(np.flatnonzero(out[run]), np.arange(lo, hi))


def test_webcam_cells_weigh_webcam_weight_times_a_hagrid_cell(webcam):
    other = read_landmark_csv(GESTURE_DATA / "hagrid512_landmarks_trainval.csv")
    data = LandmarkSet.concat([other, webcam])
    w = sample_weights(data, webcam_weight=3.0)
    cell = lambda src, lab: w[(data.source == src) & (data.labels == lab)].sum()  # noqa: E731
    assert cell(WEBCAM_FILE, "five") == pytest.approx(3 * cell(other.source[0], "five"))
    assert cell(WEBCAM_FILE, "okay") == pytest.approx(cell(WEBCAM_FILE, "five"))


def test_training_leaves_the_disputed_rows_out(webcam):
    data = webcam.subset(np.isin(webcam.labels, ["none", "five", "one"]))
    val = np.zeros(len(data), dtype=bool)
    val[::10] = True
    _, m = train(data, val, TrainConfig(epochs=1, drop_disputed=True))
    assert m["disputed_rows_left_out"] > 20
    assert m["train_rows"] == int((~val).sum()) - m["disputed_rows_left_out"]
    _, m = train(data, val, TrainConfig(epochs=1, drop_disputed=False))
    assert m["disputed_rows_left_out"] == 0


def test_mute_is_trained_as_one_and_bad_rules_are_refused():
    from gesture.errors import ConfigError
    from gesture.training import relabelled

    hagrid = read_landmark_csv(GESTURE_DATA / "hagrid_landmarks_train.csv")
    assert "mute:one" in TrainConfig().relabel_orig
    out = relabelled(hagrid, ("mute:one",))
    mute = hagrid.orig_label == "mute"
    assert mute.sum() > 200 and np.all(hagrid.labels[mute] == "none")
    assert np.all(out.labels[mute] == "one")
    assert np.array_equal(out.labels[~mute], hagrid.labels[~mute])
    assert relabelled(hagrid, ()) is hagrid
    for bad in ("mute", "mute:pointer"):
        with pytest.raises(ConfigError, match="relabel rule"):
            relabelled(hagrid, (bad,))
