import cv2
import numpy as np
import pytest

from gesture.errors import LandmarkError, SourceError
from gesture.hand import HandLandmarks
from gesture.sources import (
    CameraSource,
    ImageSource,
    RecordingWriter,
    VideoSource,
    open_source,
    read_recording,
    record,
)
from tests.gesture.helpers import GESTURE_DATA


def _hand(rng, z=True):
    lm = rng.random((21, 3))
    if not z:
        lm[:, 2] = np.nan
    return HandLandmarks(lm, rng.normal(0, 0.05, (21, 3)) if z else None, "Left", 0.9, 0.0,
                         (640, 480))


def test_image_folder_in_name_order():
    src = ImageSource([GESTURE_DATA / "images"])
    frames = list(src)
    assert len(frames) == 10 and [f.index for f in frames] == list(range(10))
    assert frames[0].name.endswith("fist.png") and frames[0].image_bgr.shape == (300, 300, 3)
    assert isinstance(open_source(str(GESTURE_DATA / "images")), ImageSource)


def test_unreadable_image_and_empty_folder(tmp_path):
    (tmp_path / "x.png").write_bytes(b"nope")
    with pytest.raises(SourceError, match="decoded"):
        list(ImageSource([tmp_path]))
    (tmp_path / "x.png").unlink()
    with pytest.raises(SourceError, match="no images"):
        ImageSource([tmp_path])


def test_missing_camera_index_is_a_source_error():
    with pytest.raises(SourceError, match="camera index 97"):
        CameraSource(97)


def test_video_file_frames_and_timestamps(tmp_path):
    path = tmp_path / "v.avi"
    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 25.0, (64, 48))
    assert w.isOpened()
    for i in range(10):
        w.write(np.full((48, 64, 3), i * 20, np.uint8))
    w.release()
    with open_source(str(path)) as src:
        assert isinstance(src, VideoSource)
        frames = list(src)
    assert len(frames) == 10
    np.testing.assert_allclose([f.t_s for f in frames], np.arange(10) / 25.0, atol=1e-3)
    assert abs(int(frames[5].image_bgr.mean()) - 100) <= 3


def test_missing_or_broken_video(tmp_path):
    with pytest.raises(SourceError, match="not found"):
        VideoSource(tmp_path / "none.mp4")
    (tmp_path / "bad.mp4").write_bytes(b"\x00" * 100)
    with pytest.raises(SourceError):
        list(VideoSource(tmp_path / "bad.mp4"))


def test_recording_round_trip_with_real_tracker(tmp_path):
    from gesture.sources import Frame
    from gesture.tracking import MediaPipeHandTracker

    photos = list(ImageSource([GESTURE_DATA / "images"]))[:2]
    blank = Frame(np.full((300, 300, 3), 90, np.uint8), 2.0, 2, "blank")
    with MediaPipeHandTracker(static_image_mode=True) as tracker:
        live = [tracker.process(f.image_bgr, f.t_s) for f in [*photos, blank]]
        with RecordingWriter(tmp_path / "r.jsonl") as wr:
            assert record([*photos, blank], tracker, wr) == 3
    back = list(read_recording(tmp_path / "r.jsonl"))
    assert [t for t, _ in back] == [0.0, 1.0, 2.0]
    assert [len(h) for _, h in back] == [1, 1, 0]  # the frame without a hand is kept
    for orig, (_, got) in zip(live, back, strict=True):
        for a, b in zip(orig, got, strict=True):
            np.testing.assert_array_equal(a.landmarks_norm, b.landmarks_norm)
            np.testing.assert_array_equal(a.world_landmarks_m, b.world_landmarks_m)
            assert (b.handedness, b.image_size_px, b.score) == (a.handedness, a.image_size_px,
                                                                a.score)


def test_hand_json_keeps_missing_z_and_world():
    rng = np.random.default_rng(3)
    for h in (_hand(rng), _hand(rng, z=False)):
        back = HandLandmarks.from_json(h.to_json())
        np.testing.assert_array_equal(back.landmarks_norm, h.landmarks_norm)  # NaN z kept
        assert back.has_z == h.has_z
        assert (back.world_landmarks_m is None) == (h.world_landmarks_m is None)


def test_malformed_recordings(tmp_path):
    p = tmp_path / "r.jsonl"
    p.write_text('{"t_s": 0, "hands": []}\n{"t_s": 1, "hands": [{"t_s": 1}]}\n')
    with pytest.raises(LandmarkError, match="line 2"):
        list(read_recording(p))
    bad = {"t_s": 1, "image_size_px": [640, 480], "landmarks_norm": [[0.1, None, 0]] * 21}
    import json
    p.write_text(json.dumps({"t_s": 1, "hands": [bad]}) + "\n")
    with pytest.raises(LandmarkError, match="NaN"):
        list(read_recording(p))
    with pytest.raises(SourceError):
        list(read_recording(tmp_path / "missing.jsonl"))


def test_hand_landmarks_validation():
    with pytest.raises(LandmarkError, match="shape"):
        HandLandmarks(np.zeros((20, 3)), None, None, 1.0, 0.0, (640, 480))
    with pytest.raises(LandmarkError, match="NaN"):
        HandLandmarks(np.full((21, 3), np.nan), None, None, 1.0, 0.0, (640, 480))
    with pytest.raises(LandmarkError, match="handedness"):
        HandLandmarks(np.zeros((21, 3)), None, "left", 1.0, 0.0, (640, 480))
    with pytest.raises(LandmarkError, match="image_size"):
        HandLandmarks(np.zeros((21, 3)), None, None, 1.0, 0.0, (0, 480))
    h = HandLandmarks(np.zeros((21, 2)), None, None, 1.0, 0.0, (640, 480))
    assert not h.has_z
