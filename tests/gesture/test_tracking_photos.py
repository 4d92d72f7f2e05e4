"""Real MediaPipe Hands on the ten real photos, end to end through the committed classifier."""

import cv2
import numpy as np
import pytest

from gesture.classifier import GestureClassifier
from gesture.errors import SourceError
from gesture.sources import ImageSource, read_image
from gesture.tracking import MediaPipeHandTracker
from tests.gesture.helpers import GESTURE_DATA, PHOTOS


@pytest.fixture(scope="module")
def tracker():
    with MediaPipeHandTracker(static_image_mode=True) as t:
        yield t


@pytest.fixture(scope="module")
def classifier():
    return GestureClassifier.load_default()


@pytest.fixture(scope="module")
def photo_hands(tracker):
    out = {}
    for fr in ImageSource([GESTURE_DATA / "images"]):
        out[fr.name.rsplit("/", 1)[-1]] = (fr.image_bgr, tracker.process(fr.image_bgr, fr.t_s))
    return out


def test_every_photo_has_a_hand(photo_hands):
    assert set(photo_hands) == set(PHOTOS)
    for name, (img, hands) in photo_hands.items():
        assert hands, f"no hand found in {name}"
        h = hands[0]
        assert h.image_size_px == (img.shape[1], img.shape[0])
        assert h.landmarks_norm.shape == (21, 3) and h.has_z
        assert h.world_landmarks_m is not None and 0.3 < h.score <= 1.0
        # the world landmarks are metric and hand-sized: wrist to middle MCP 5-15 cm
        assert 0.05 < np.linalg.norm(h.world_landmarks_m[9] - h.world_landmarks_m[0]) < 0.15


@pytest.mark.parametrize("name", sorted(PHOTOS))
def test_photo_gesture_is_right(photo_hands, classifier, name):
    hand = photo_hands[name][1][0]
    r = classifier.classify(hand)
    assert r.gesture == PHOTOS[name], f"{name}: {r.gesture} ({r.confidence:.2f})"
    assert r.confidence == pytest.approx(r.probs[r.gesture])
    assert sum(r.probs.values()) == pytest.approx(1.0)


def test_mirror_convention(tracker, photo_hands):
    img, hands = photo_hands["palm.png"]
    # palm.png: palm toward the camera, thumb on the image's left -> the person's LEFT hand
    assert hands[0].handedness == "Left"
    flipped = tracker.process(np.ascontiguousarray(img[:, ::-1]), 0.0)
    assert flipped and {hands[0].handedness, flipped[0].handedness} == {"Left", "Right"}
    # the same frame declared as a selfie view keeps MediaPipe's own label: the opposite one
    with MediaPipeHandTracker(static_image_mode=True, mirrored=True) as selfie:
        assert selfie.process(img, 0.0)[0].handedness != hands[0].handedness


def test_no_hand_in_a_blank_frame(tracker):
    assert tracker.process(np.full((480, 640, 3), 127, np.uint8), 0.0) == []


def test_bad_frames_and_images_are_typed_errors(tracker, tmp_path):
    with pytest.raises(SourceError, match="BGR uint8"):
        tracker.process(np.zeros((480, 640), np.uint8), 0.0)
    with pytest.raises(SourceError, match="BGR uint8"):
        tracker.process(np.zeros((480, 640, 3), np.float32), 0.0)
    bad = tmp_path / "broken.png"
    bad.write_bytes(b"\x89PNG not really")
    with pytest.raises(SourceError, match="decoded"):
        read_image(bad)
    with pytest.raises(SourceError, match="not found"):
        read_image(tmp_path / "missing.png")


def test_video_mode_tracks_a_sequence(classifier):
    img = read_image(GESTURE_DATA / "images" / "one.png")
    frame = cv2.copyMakeBorder(img, 90, 90, 170, 170, cv2.BORDER_REPLICATE)  # 640 x 480
    with MediaPipeHandTracker(static_image_mode=False) as video:
        results = [video.process(np.roll(frame, 3 * i, axis=1), i / 30) for i in range(8)]
    assert all(results)
    assert all(classifier.classify(r[0]).gesture == "one" for r in results)
    xs = [r[0].landmarks_norm[8, 0] for r in results]
    assert np.all(np.diff(xs) > 0)  # the fingertip moves right with the image
