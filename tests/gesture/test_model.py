"""The committed model: metadata, accuracy on the validation split of the shared data, errors."""

import json
import shutil

import numpy as np
import pytest

from gesture.classifier import DEFAULT_MODEL, GestureClassifier
from gesture.datasets import CLASSES, read_shared_data, sha256_file
from gesture.errors import ModelError
from gesture.features import FEATURE_VERSION
from gesture.training import TrainConfig, relabelled, validation_mask
from tests.gesture.helpers import GESTURE_DATA

KZ = "kazuhito_format_keypoints.csv"


@pytest.fixture(scope="module")
def clf():
    return GestureClassifier.load_default()


@pytest.fixture(scope="module")
def data_val():
    """The shared rows labelled as the model was trained (HaGRID mute as one) and its split."""
    data, _ = read_shared_data(GESTURE_DATA)
    cfg = TrainConfig.from_json(GestureClassifier.load_default().metadata["config"])
    val = validation_mask(data, np.random.default_rng(cfg.split_seed))
    return relabelled(data, cfg.relabel_orig), val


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
    """Accuracy of the model's decision (most probable class, then the reject thresholds)."""
    rule = GestureClassifier.load_default().reject
    return float(np.mean(rule.decide(probs[mask]) == data.label_idx()[mask]))


def test_validation_accuracy_per_source(probs, data_val):
    """Held-out rows (see gesture.training): what the committed model reaches, per source."""
    data, val = data_val
    hg512 = val & (data.source == "hagrid512_landmarks_trainval.csv")  # held-out people
    assert hg512.sum() == 84 and _acc(probs, data, hg512) >= 83 / 84
    # hagrid_train's random 15 %, its `mute` rows scored as `one` (trained so): measured 0.976
    assert _acc(probs, data, val & (data.source == "hagrid_landmarks_train.csv")) >= 0.97
    for author in ("0xSamantha", "CharlesCai7 (caiysh)", "Federico Ribaldi",
                   "Nikita Kiselov (kinivi)"):
        assert _acc(probs, data, val & (data.group == author)) >= 0.97, author
    # Kazuhito's last 20 % per class: new poses and label noise (see README); measured 0.666:
    # the price of the reject floor (0.89) that rejects 97 % of the validation relaxed hands
    # (0.815 without it, 0.924 before the relaxed-hand negatives: README "Held out by person")
    assert _acc(probs, data, val & (data.group == "Kazuhito Takahashi")) >= 0.66
    # relaxed hands of the no_gesture users validated on (not trained on): measured 0.984 (61/62)
    assert _acc(probs, data, val & (data.source == "hagrid_no_gesture_train.csv")) >= 0.98


def test_every_webcam_authors_rows_including_rotated_hands(probs, data_val):
    """All rows of each author (80 % of them were trained on): measured 0.888 for Kazuhito
    (0.956 before the reject floor), whose held-out 20 % holds pointers aimed at the camera that
    look like fists in 2-D, and 0.985-1.0 for the others. The honest per-author figure is the
    held-out-by-person one below. Label smoothing does not memorize the odd training rows
    plain cross-entropy fitted (kazuhito_format_keypoints.csv line 5321, a 0xSamantha
    "Thumbs Up", is a scrambled track)."""
    data, _ = data_val
    for author in np.unique(data.group[data.source == KZ]):
        need = 0.88 if author == "Kazuhito Takahashi" else 0.98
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


def test_metadata_records_the_held_out_figures_by_person(clf, data_val):
    """Trained with --report-holdout: five trainings, each without one fold of people (a webcam
    author; a fifth of HaGRID's val and relaxed-hand users), scored on that fold. The figures
    below are the measured ones (README); the recomputation of a fold is the slow test."""
    data, _ = data_val
    h = clf.metadata["metrics_holdout_by_person"]
    assert set(h["per_fold"]) == {"0", "1", "2", "3", "4"}
    assert sum(f["test_rows"] for f in h["per_fold"].values()) == int(np.sum(
        (data.source == KZ) | (data.source == "hagrid_no_gesture_train.csv")
        | ((data.source == "hagrid512_landmarks_trainval.csv") & (data.split == "val"))))
    for key in ("hagrid_people", "hagrid_people_gestures", "relaxed_rejected", "thumbs_up_kept",
                "webcam_rotated"):
        cell = h[key]
        assert cell["wrong"] == round((1 - cell["accuracy"]) * cell["n"]), key
    assert h["hagrid_people"]["n"] == 84 + 229 and h["relaxed_rejected"]["n"] == 229
    assert set(h["webcam"]) == set(np.unique(data.group[data.source == KZ]))
    for kind in ("streams_relaxed", "streams_spliced"):
        s = h[kind]
        assert s["minutes"] > 30
        assert s["n_false"] == sum(s["false_commands"].values())
        assert s["false_per_min"] == pytest.approx(s["n_false"] / s["minutes"], abs=1e-3)
    assert h["streams_spliced"]["intended_commands"] > 100


def test_held_out_people_figures_issue_16(clf):
    """The "Done when" lines of issue 16, as measured by person (README table): which are met
    and which are not is recorded here so that a retrained model cannot silently fall back."""
    h = clf.metadata["metrics_holdout_by_person"]
    assert h["hagrid_people"]["accuracy"] >= 0.965         # 0.968 (goal 0.9975: not met)
    assert h["hagrid_people_gestures"]["wrong"] <= 1       # 83 / 84
    assert h["relaxed_rejected"]["accuracy"] >= 0.95       # 0.961 (goal 0.95: met)
    assert h["thumbs_up_kept"]["accuracy"] >= 0.985        # 0.986 (goal 0.99: not met)
    # false commands < 1 per 10 min of relaxed-hand streams (goal met: 1 in 40 min)
    assert 10 * h["streams_relaxed"]["false_per_relaxed_min"] < 1.0
    sp = h["streams_spliced"]
    assert sp["right_commands"] >= 0.94 * sp["intended_commands"]  # 174 / 185
    assert h["webcam_rotated"]["accuracy"] >= 0.76          # 0.764 (goal 0.98: not met)
    for key in ("hagrid_people", "relaxed_rejected", "thumbs_up_kept", "webcam_rotated"):
        lo, hi = h[key]["ci95"]
        assert lo <= h[key]["accuracy"] <= hi, key
    assert len(h["threshold_curve"]) >= 5


def test_disputed_rows_were_not_trained_on(clf):
    assert clf.metadata["config"]["drop_disputed"] is True
    assert 0 < clf.metadata["metrics_validation"]["disputed_rows_left_out"] < 60


def test_reject_thresholds_are_the_models_own(clf):
    t = clf.metadata["reject_thresholds"]
    assert set(t) == set(CLASSES) and t["none"] == 0.0
    assert all(0.5 <= t[c] <= 0.97 for c in CLASSES if c != "none")
    assert clf.reject.to_json() == t
