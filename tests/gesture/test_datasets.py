import numpy as np
import pytest

from gesture.datasets import CLASSES, normalize_label, read_landmark_csv, read_shared_data
from gesture.errors import LandmarkError, SourceError
from tests.gesture.helpers import GESTURE_DATA, shared_path


def test_reads_the_four_shared_files_with_their_conventions():
    data, hashes = read_shared_data(GESTURE_DATA)
    assert len(data) == 3106 + 748 + 6463 + 229
    assert set(hashes) == {"hagrid_landmarks_train.csv", "hagrid512_landmarks_trainval.csv",
                           "kazuhito_format_keypoints.csv", "hagrid_no_gesture_train.csv"}
    assert set(np.unique(data.labels)) == set(CLASSES)
    kz = data.source == "kazuhito_format_keypoints.csv"
    rel = data.source == "hagrid_no_gesture_train.csv"
    assert np.all(np.isnan(data.points[kz | rel, :, 2]))    # 2-D only
    assert np.all(np.isfinite(data.points[~kz & ~rel]))     # HaGRID has z
    assert np.allclose(data.points[kz, 0, :2], 0)           # wrist-relative
    assert len(np.unique(data.group[kz])) == 5              # five webcam authors
    hg = data.source == "hagrid512_landmarks_trainval.csv"
    assert (data.split[hg] == "val").sum() == 84
    assert not data.aspect_known[data.source == "hagrid_landmarks_train.csv"].any()


def test_relaxed_hands_are_2d_negatives_of_140_users_with_unknown_aspect():
    d = read_landmark_csv(shared_path("hagrid_no_gesture_train.csv"))
    assert len(d) == 229 and set(d.labels) == {"none"} and set(d.orig_label) == {"no_gesture"}
    assert len(np.unique(d.group)) == 140 and "" not in set(d.group)
    assert np.all(np.isnan(d.points[..., 2])) and np.all(np.isfinite(d.points[..., :2]))
    assert not d.aspect_known.any()
    # normalized coordinates scaled like a HaGRID-512 frame (512 x 683), not left in 0..1
    assert 100 < np.ptp(d.points[..., 1]) < 683 + 50


def test_hagrid512_rows_are_scaled_by_their_own_image_size(tmp_path):
    d = read_landmark_csv(shared_path("hagrid512_landmarks_trainval.csv"))
    # pixel units: the wrist lies inside its image
    assert d.points[:, 0, 0].max() < 1200 and d.points[:, 0, 0].max() > 100


def test_labels():
    assert normalize_label("", "x") == "none"
    assert normalize_label("none(fist)", "x") == "none"
    assert normalize_label("thumbs up", "x") == "thumbs up"
    with pytest.raises(LandmarkError, match="line 7"):
        normalize_label("six", "f.csv line 7")


def test_wrong_columns_are_a_typed_error(tmp_path):
    p = tmp_path / "bad.csv"
    p.write_text("label,a0,b0\none,1,2\n")
    with pytest.raises(LandmarkError, match="missing column"):
        read_landmark_csv(p)


def test_nan_and_text_values_name_the_line(tmp_path):
    head = "label8," + ",".join(f"x{i},y{i}" for i in range(21))
    good = ",".join(["0.1"] * 42)
    p = tmp_path / "nan.csv"
    p.write_text(f"{head}\none,{good}\none,{good.replace('0.1', 'nan', 1)}\n")
    with pytest.raises(LandmarkError, match="line 3"):
        read_landmark_csv(p)
    p.write_text(f"{head}\none,{good.replace('0.1', 'abc', 1)}\n")
    with pytest.raises(LandmarkError, match="line 2"):
        read_landmark_csv(p)


def test_missing_file_is_a_source_error(tmp_path):
    with pytest.raises(SourceError):
        read_landmark_csv(tmp_path / "nope.csv")
    with pytest.raises(SourceError, match="missing"):
        read_shared_data(tmp_path)
