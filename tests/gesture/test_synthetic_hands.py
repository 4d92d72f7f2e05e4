"""The synthesizer's hands look like real hands: the real recorded hands of the shared data (and
the trained classifier, once committed) recognize each synthesized gesture."""

from __future__ import annotations

import numpy as np
import pytest

from gesture.datasets import read_shared_data
from gesture.errors import ConfigError
from gesture.features import canonical_points
from gesture.synthetic_hands import GESTURES, HandSynthesizer, SynthConfig

N_PER_GESTURE = 30


@pytest.fixture(scope="module")
def real_hands(request):
    from tests.conftest import SHARED_DATA
    ls, _ = read_shared_data(SHARED_DATA / "gestures")
    cp = canonical_points(ls.points)[0]
    return cp[..., :2].reshape(len(ls), -1), ls.labels


def synth_batch(gesture: str, seed: int, n: int = N_PER_GESTURE):
    syn = HandSynthesizer(np.random.default_rng(seed))
    rng = np.random.default_rng(seed + 1000)
    return [syn.hand(gesture, tuple(rng.uniform([100, 100], [540, 380])),
                     float(rng.uniform(0.35, 0.8)), k / 30, hold=False) for k in range(n)]


@pytest.mark.parametrize("gesture", GESTURES)
def test_real_hands_nearest_to_synthetic_ones_share_the_gesture(real_hands, gesture):
    """15-nearest-neighbour vote among ~10k real labelled hands (canonical 2-D landmarks)."""
    xy, labels = real_hands
    hits = 0
    for h in synth_batch(gesture, seed=7):
        c = canonical_points(h.landmarks_px())[0]
        d = np.linalg.norm(xy - c[0, :, :2].reshape(-1), axis=1)
        nn = labels[np.argpartition(d, 15)[:15]]
        vals, counts = np.unique(nn, return_counts=True)
        hits += vals[np.argmax(counts)] == gesture
    need = 0.7 if gesture in ("thumbs up", "none") else 0.9
    assert hits / N_PER_GESTURE >= need, f"{gesture}: {hits}/{N_PER_GESTURE}"


def test_index_tip_is_the_anchor_and_depth_sets_size():
    syn = HandSynthesizer(np.random.default_rng(1), SynthConfig(tracker_noise_m=0.0,
                                                                tremor_m=0.0, sway_m=0.0))
    near = syn.hand("one", (200.0, 150.0), 0.4, 0.0)
    far = syn.hand("one", (200.0, 150.0), 0.8, 0.0)
    for h in (near, far):
        np.testing.assert_allclose(h.landmarks_px()[8, :2], [200.0, 150.0], atol=1e-9)
    span = lambda h: np.linalg.norm(h.landmarks_px()[5, :2] - h.landmarks_px()[17, :2])  # noqa: E731
    assert span(near) == pytest.approx(2 * span(far), rel=0.05)
    assert span(near) == pytest.approx(syn.palm_width_px(0.4), rel=0.1)


def test_tremor_and_noise_are_small_and_seeded():
    a = [HandSynthesizer(np.random.default_rng(5)).hand("one", (320, 240), 0.5, k / 30)
         for k in range(60)]
    b = [HandSynthesizer(np.random.default_rng(5)).hand("one", (320, 240), 0.5, k / 30)
         for k in range(60)]
    np.testing.assert_array_equal(a[10].landmarks_norm, b[10].landmarks_norm)
    syn = HandSynthesizer(np.random.default_rng(5))
    wrist = np.array([syn.hand("one", (320, 240), 0.5, k / 30).landmarks_px()[0, :2]
                      for k in range(90)])
    jitter = wrist.std(axis=0)
    assert np.all(jitter > 0.3) and np.all(jitter < 8.0)  # pixels at 0.5 m, 640 px wide


def test_mirroring_and_handedness_flip_the_image():
    kw = dict(tracker_noise_m=0.0, tremor_m=0.0, sway_m=0.0, angle_jitter_deg=0.0)
    right = HandSynthesizer(np.random.default_rng(2), SynthConfig(mirrored=False, **kw))
    mirror = HandSynthesizer(np.random.default_rng(2), SynthConfig(mirrored=True, **kw))
    thumb_r = right.hand("five", (320, 240), 0.5, 0.0).landmarks_px()[4, 0]
    thumb_m = mirror.hand("five", (320, 240), 0.5, 0.0).landmarks_px()[4, 0]
    assert thumb_r - 320 == pytest.approx(-(thumb_m - 320), rel=0.05)


def test_bad_input_is_a_typed_error():
    syn = HandSynthesizer(np.random.default_rng(0))
    with pytest.raises(ConfigError, match="unknown gesture 'wave'"):
        syn.hand("wave", (1, 1), 0.5, 0.0)
    with pytest.raises(ConfigError, match="depth_m"):
        syn.hand("one", (1, 1), 0.0, 0.0)
    with pytest.raises(ConfigError, match="hfov_deg"):
        SynthConfig(hfov_deg=5)


@pytest.mark.parametrize("gesture", GESTURES)
def test_the_real_trained_classifier_recognizes_synthetic_hands(gesture):
    from gesture.classifier import GestureClassifier

    clf = GestureClassifier.load_default()
    hands = synth_batch(gesture, seed=11)
    probs = clf.probs_from_points(np.array([h.landmarks_px() for h in hands]))
    got = np.array(clf.classes)[probs.argmax(axis=1)]
    need = 0.8 if gesture == "none" else 0.95
    vals, counts = np.unique(got, return_counts=True)
    assert (got == gesture).mean() >= need, dict(zip(vals, counts, strict=True))
    if gesture != "none":  # confident enough for the recognizer's enter threshold (0.85)
        assert np.median(probs.max(axis=1)) >= 0.85


def test_the_pen_itself_trembles_around_the_path():
    syn = HandSynthesizer(np.random.default_rng(8))
    tips = np.array([syn.hand("one", (300.0, 200.0), 0.5, k / 30).landmarks_px()[8, :2]
                     for k in range(120)])
    err = np.linalg.norm(tips - [300.0, 200.0], axis=1)
    assert 0.3 < err.mean() < 6.0  # pixels: a steady human fingertip, not a plotter


@pytest.mark.parametrize("gesture", [g for g in GESTURES if g != "none"])
def test_every_virtual_person_holds_a_recognizable_pose(gesture):
    """A held pose is one draw per person: it must pass the recognizer's enter threshold for
    (almost) every person, or the demo's operator could never trigger that command."""
    from gesture.classifier import GestureClassifier

    clf = GestureClassifier.load_default()
    pts = [HandSynthesizer(np.random.default_rng(s)).hand(gesture, (320, 300), 0.55, 0.0)
           .landmarks_px() for s in range(40)]
    p = clf.probs_from_points(np.array(pts))[:, clf.classes.index(gesture)]
    assert (p >= 0.85).mean() >= 0.95, np.sort(p)[:5]
