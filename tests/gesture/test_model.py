"""The committed model: metadata, accuracy on the validation split of the shared data, errors."""

import json
import shutil

import numpy as np
import pytest

from gesture.classifier import DEFAULT_MODEL, GestureClassifier
from gesture.datasets import CLASSES, read_shared_data, sha256_file
from gesture.errors import ModelError
from gesture.features import FEATURE_VERSION
from gesture.training import validation_mask
from tests.gesture.helpers import GESTURE_DATA

KZ = "kazuhito_format_keypoints.csv"


@pytest.fixture(scope="module")
def clf():
    return GestureClassifier.load_default()


@pytest.fixture(scope="module")
def data_val():
    data, _ = read_shared_data(GESTURE_DATA)
    split_seed = GestureClassifier.load_default().metadata["config"]["split_seed"]
    return data, validation_mask(data, np.random.default_rng(split_seed))


@pytest.fixture(scope="module")
def probs(clf, data_val):
    return clf.probs_from_points(data_val[0].points)


def test_metadata_describes_the_model_and_its_data(clf):
    m = clf.metadata
    assert m["classes"] == list(CLASSES) and m["feature_version"] == FEATURE_VERSION
    for f in m["data_files"]:
        assert sha256_file(GESTURE_DATA / f["name"]) == f["sha256"], f["name"]
    assert 0.2 < clf.temperature < 10
    assert DEFAULT_MODEL.stat().st_size < 1_000_000


def _acc(probs, data, mask):
    return float(np.mean(np.argmax(probs[mask], axis=1) == data.label_idx()[mask]))


def test_validation_accuracy_per_source(probs, data_val):
    """Held-out rows (see gesture.training): what the committed model reaches, per source."""
    data, val = data_val
    hg512 = val & (data.source == "hagrid512_landmarks_trainval.csv")  # held-out people
    assert hg512.sum() == 84 and _acc(probs, data, hg512) >= 83 / 84
    assert _acc(probs, data, val & (data.source == "hagrid_landmarks_train.csv")) >= 0.98
    for author in ("0xSamantha", "CharlesCai7 (caiysh)", "Federico Ribaldi",
                   "Nikita Kiselov (kinivi)"):
        assert _acc(probs, data, val & (data.group == author)) >= 0.97, author
    # Kazuhito's last 20 % per class: new poses and label noise (see README); measured 0.924
    assert _acc(probs, data, val & (data.group == "Kazuhito Takahashi")) >= 0.91


def test_every_webcam_authors_rows_including_rotated_hands(probs, data_val):
    """All rows of each author (80 % of them were trained on): measured 0.980 for Kazuhito,
    whose held-out 20 % holds pointers aimed at the camera that look like fists in 2-D, and
    0.992-1.0 for the others. The honest per-author figure is the blocked cross-validation
    below. Label smoothing does not memorize the
    odd training rows plain cross-entropy fitted (kazuhito_format_keypoints.csv line 5321,
    a 0xSamantha "Thumbs Up", is a scrambled track)."""
    data, _ = data_val
    for author in np.unique(data.group[data.source == KZ]):
        need = 0.975 if author == "Kazuhito Takahashi" else 0.98
        assert _acc(probs, data, data.group == author) >= need, author


def test_confidence_is_calibrated_on_validation(probs, data_val):
    data, val = data_val
    p = probs[val]
    conf, ok = p.max(axis=1), np.argmax(p, axis=1) == data.label_idx()[val]
    bins = np.minimum((conf * 10).astype(int), 9)
    ece = sum(abs(conf[bins == b].mean() - ok[bins == b].mean()) * (bins == b).mean()
              for b in range(10) if np.any(bins == b))
    assert ece < 0.05
    assert conf[ok].mean() > conf[~ok].mean() + 0.1


def test_model_file_errors(tmp_path):
    with pytest.raises(ModelError, match="metadata missing"):
        GestureClassifier.load(tmp_path / "none.pt")
    shutil.copy(DEFAULT_MODEL, tmp_path / "m.pt")
    meta = json.loads(DEFAULT_MODEL.with_suffix(".json").read_text())
    (tmp_path / "m.json").write_text(json.dumps(dict(meta, feature_version="v0")))
    with pytest.raises(ModelError, match="feature version"):
        GestureClassifier.load(tmp_path / "m.pt")
    (tmp_path / "m.json").write_text(json.dumps(dict(meta, hidden=[32, 16])))
    with pytest.raises(ModelError, match="do not fit"):
        GestureClassifier.load(tmp_path / "m.pt")
    (tmp_path / "m.json").write_text(json.dumps(meta))
    (tmp_path / "m.pt").write_bytes(b"garbage")
    with pytest.raises(ModelError, match="cannot load"):
        GestureClassifier.load(tmp_path / "m.pt")


def test_metadata_records_leave_one_author_out(clf):
    """Trained with --report-loso: every webcam author (and the hagrid_landmarks_train file)
    left out once, measured on its rows. The recomputation is the slow test in test_training."""
    loo = clf.metadata["metrics_leave_one_out"]
    assert set(loo) == {"author:0xSamantha", "author:CharlesCai7 (caiysh)",
                        "author:Federico Ribaldi", "author:Kazuhito Takahashi",
                        "author:Nikita Kiselov (kinivi)", "source:hagrid_landmarks_train.csv"}
    for unit in loo.values():
        wrong = sum(unit["errors"].values())
        assert wrong == round((1 - unit["accuracy"]) * unit["n"])
        assert sum(c["n"] for c in unit["per_source_label"].values()) == unit["n"]


def test_hagrid_file_left_out_whole_is_read_right_on_the_gestures_seen_elsewhere(clf):
    """Without all 3106 rows of hagrid_landmarks_train (other people than HaGRID's val split,
    MediaPipe 0.10.10): its eight-gesture rows measured 0.983 (1551 rows). Its `call`, `mute`,
    `stop` and `stop_inverted` negatives exist in no other file, so the whole unit reads 0.655."""
    per = clf.metadata["metrics_leave_one_out"]["source:hagrid_landmarks_train.csv"][
        "per_source_label"]
    ours = ("like", "ok", "one", "palm", "peace", "rock")
    n = sum(per[lab]["n"] for lab in ours)
    assert n == 1551
    assert sum(per[lab]["accuracy"] * per[lab]["n"] for lab in ours) / n >= 0.975
    assert per["fist"]["accuracy"] >= 0.98


def test_metadata_records_blocked_cross_validation_of_every_webcam_row(clf, data_val):
    """Trained with --report-cv: each author's every row scored by a model that never saw its
    stretch of the recording. Measured: 0xSamantha 0.987, Charles 0.991, Federico 1.0, kinivi 1.0,
    Kazuhito 0.962 (0.967 on undisputed rows; 0.919 on the last fifth). The recomputation of a
    fold is the slow test in test_training."""
    data, _ = data_val
    cv = clf.metadata["metrics_blocked_cv"]
    assert set(cv) == set(np.unique(data.group[data.source == KZ]))
    for author, unit in cv.items():
        assert unit["n"] == int(np.sum(data.group == author))
        assert sum(unit["errors"].values()) == round((1 - unit["accuracy"]) * unit["n"])
        assert len(unit["per_fold"]) == 5
        assert unit["accuracy_undisputed"] >= unit["accuracy"]
        need = 0.96 if author == "Kazuhito Takahashi" else 0.98
        assert unit["accuracy"] >= need, author


def test_disputed_rows_were_not_trained_on(clf):
    assert clf.metadata["config"]["drop_disputed"] is True
    assert 0 < clf.metadata["metrics_validation"]["disputed_rows_left_out"] < 60
