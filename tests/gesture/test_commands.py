import functools
import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gesture.classifier import GestureReading
from gesture.commands import (
    DEFAULT_COMMANDS_TOML,
    CommandConfig,
    CommandRecognizer,
    hand_depth_m,
    pen_px,
)
from gesture.datasets import read_landmark_csv
from gesture.errors import ConfigError
from tests.gesture.helpers import hand_from_points_px, shared_path

DT = 1 / 30


class FakeClock:
    """An injected clock for the recognizer (virtual time)."""

    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


@pytest.fixture(scope="module")
def real_hand_px():
    d = read_landmark_csv(shared_path("hagrid512_landmarks_trainval.csv"))
    p = d.points[0].copy()
    p -= p[0]
    return p * (120.0 / np.linalg.norm(p[9, :2]))  # wrist-middle MCP 120 px


def reading(g, c=0.99):
    return GestureReading(g, c, {g: c})


def run(rec, clock, seq, hand):
    """Feed (gesture|None, confidence) per frame at 30 FPS; collect the commands."""
    out = []
    for g, c in seq:
        clock.t += DT
        if g is None:
            out += rec.update(None, None)
        else:
            out += rec.update(reading(g, c), hand)
    return out


@pytest.fixture
def rec_clock():
    clock = FakeClock()
    return CommandRecognizer(CommandConfig(), clock=clock), clock


@pytest.fixture
def hand(real_hand_px):
    return hand_from_points_px(real_hand_px)


def test_flicker_never_triggers(rec_clock, hand):
    rec, clock = rec_clock
    seq = [("five", 0.99)] * 10
    for g in ["rock", "thumbs up", "okay", "one", "two"] * 6:  # one frame of each, in between
        seq += [(g, 0.99), ("five", 0.99), ("five", 0.99)]
    assert run(rec, clock, seq, hand) == []


def test_held_gesture_triggers_once_after_its_hold(rec_clock, hand):
    rec, clock = rec_clock
    cmds = run(rec, clock, [("three", 0.99)] * 4, hand)
    assert cmds == []  # 4 frames < hold_frames (5)
    cmds = run(rec, clock, [("three", 0.99)] * 60, hand)
    assert [c.kind for c in cmds] == ["next_formation"]
    assert cmds[0].gesture == "three" and cmds[0].confidence == pytest.approx(0.99)


def test_takeoff_needs_the_long_hold(rec_clock, hand):
    rec, clock = rec_clock
    assert run(rec, clock, [("thumbs up", 0.99)] * 25, hand) == []  # 0.83 s < 1 s
    t_first = clock.t - 24 * DT
    cmds = run(rec, clock, [("thumbs up", 0.99)] * 10, hand)
    assert [c.kind for c in cmds] == ["takeoff"]
    assert 1.0 <= cmds[0].t_s - t_first < 1.0 + DT


def test_low_confidence_does_not_start_but_hysteresis_keeps(rec_clock, hand):
    rec, clock = rec_clock
    assert run(rec, clock, [("rock", 0.7)] * 60, hand) == []  # below enter (0.85)
    cmds = run(rec, clock, [("one", 0.95)] * 9 + [("one", 0.7)] * 30, hand)  # 9 frames: 0.27 s
    kinds = [c.kind for c in cmds]
    assert kinds[0] == "draw" and kinds.count("pen") == 30 and "pen_up" not in kinds


def test_drawing_emits_pen_samples_and_exactly_one_pen_up(rec_clock, hand):
    rec, clock = rec_clock
    cmds = run(rec, clock, [("one", 0.99)] * 20 + [("five", 0.99)] * 20, hand)
    kinds = [c.kind for c in cmds]
    # hold: 5 frames and 0.25 s -> the 9th frame (8 intervals of 1/30 s) confirms "draw";
    # the 3rd "five" frame releases it (release_frames = 3)
    assert kinds == ["draw"] + ["pen"] * 11 + ["pen_up"]
    assert all(c.pen_px == pytest.approx(pen_px(hand)) for c in cmds[:-1])
    assert all(c.depth_m is not None and c.depth_m > 0 for c in cmds)
    assert not rec.stroke_open


def test_one_bad_frame_does_not_break_a_stroke(rec_clock, hand):
    rec, clock = rec_clock
    seq = [("one", 0.99)] * 10 + [("okay", 0.99)] + [("one", 0.99)] * 10 + [(None, 0)] \
        + [("one", 0.99)] * 10
    kinds = [c.kind for c in run(rec, clock, seq, hand)]
    assert kinds.count("draw") == 1 and "pen_up" not in kinds and "hand_lost" not in kinds


def test_hand_loss_closes_the_stroke_and_is_reported_once(rec_clock, hand):
    rec, clock = rec_clock
    run(rec, clock, [("two", 0.99)] * 10, hand)
    assert rec.stroke_open
    cmds = run(rec, clock, [(None, 0)] * 60, hand)
    assert [c.kind for c in cmds] == ["pen_up", "hand_lost"]
    assert cmds[1].t_s - (clock.t - 60 * DT) >= 0.4 - 1e-9
    # the hand comes back: no stroke, a fresh hold is needed
    assert run(rec, clock, [("two", 0.99)] * 8, hand) == []
    assert [c.kind for c in run(rec, clock, [("two", 0.99)] * 1, hand)] == ["erase"]


def test_one_shot_command_fires_again_only_after_another_gesture(rec_clock, hand):
    rec, clock = rec_clock
    kinds = [c.kind for c in run(rec, clock, [("four", 0.99)] * 90, hand)]
    assert kinds == ["toggle_follow"]
    kinds = [c.kind for c in run(rec, clock, [("none", 0.99)] * 10 + [("four", 0.99)] * 10, hand)]
    assert kinds == ["toggle_follow"]


def test_explicit_time_overrides_clock(hand):
    rec = CommandRecognizer(CommandConfig(), clock=lambda: pytest.fail("clock used"))
    out = []
    for i in range(10):
        out += rec.update(reading("three"), hand, t_s=i * DT)
    assert [c.kind for c in out] == ["next_formation"]


def test_depth_grows_as_the_palm_shrinks(real_hand_px):
    depths = [hand_depth_m(hand_from_points_px(real_hand_px * s)) for s in (2.0, 1.0, 0.5, 0.25)]
    assert all(a < b for a, b in itertools.pairwise(depths))
    assert depths[2] == pytest.approx(2 * depths[1], rel=1e-9)  # pinhole: inverse to size


def test_depth_pinhole_value():
    # palm length 95 mm appearing as 100 px on a 640 px wide, 60 deg camera
    p = np.zeros((21, 2))
    p[9] = (0, -100.0)
    p[5], p[17] = (-20.0, -95.0), (20.0, -85.0)  # narrow (foreshortened) width
    p[8] = (-25.0, -170.0)
    f_px = 320 / math.tan(math.radians(30))
    hand = hand_from_points_px(p)
    assert hand_depth_m(hand) == pytest.approx(f_px * 0.095 / 100.0, rel=1e-9)
    assert pen_px(hand) == pytest.approx((295.0, 70.0))


def test_default_toml_is_the_default_config():
    assert CommandConfig.from_toml(DEFAULT_COMMANDS_TOML) == CommandConfig()


def test_bad_configs_are_typed_errors(tmp_path):
    p = tmp_path / "c.toml"
    for text, msg in [('[mapping]\n"six" = "takeoff"\n', "unknown gesture"),
                      ('[mapping]\n"one" = "fly_away"\n', "unknown command"),
                      ("[confidence]\nenter = 0.5\nstay = 0.9\n", "stay"),
                      ("[hold]\nhold_frames = 0\n", ">= 1"),
                      ("[holds]\n", "unknown section"),
                      ("[hold]\nhold_ss = 1\n", "unknown key"),
                      ("[hold\n", "invalid TOML")]:
        p.write_text(text)
        with pytest.raises(ConfigError, match=msg):
            CommandConfig.from_toml(p)
    with pytest.raises(ConfigError, match="cannot read"):
        CommandConfig.from_toml(tmp_path / "missing.toml")


@functools.cache
def _property_hand():
    d = read_landmark_csv(shared_path("hagrid512_landmarks_trainval.csv")).points[0]
    return hand_from_points_px((d - d[0]) * 0.3)


GESTURES = ["one", "two", "three", "four", "five", "okay", "rock", "thumbs up", "none", None]


@settings(max_examples=60, deadline=None)
@given(seq=st.lists(st.tuples(st.sampled_from(GESTURES), st.floats(0.0, 1.0)), max_size=120))
def test_property_commands_need_a_held_confident_gesture(seq):
    """Whatever the stream: a command fires only after its gesture was read, confidently, for
    the hold in a row; every opened stroke is closed at most once; pen samples only in a stroke."""
    hand = _property_hand()
    cfg = CommandConfig()
    rec = CommandRecognizer(cfg, clock=lambda: 0.0)
    run_g, run_n, run_t0, open_ = None, 0, 0.0, False
    for i, (g, c) in enumerate(seq):
        t = i * DT
        cmds = rec.update(None if g is None else reading(g, c), None if g is None else hand, t)
        ok = g is not None and c >= cfg.enter_confidence
        if ok and g == run_g:
            run_n += 1
        else:
            run_g, run_n, run_t0 = (g, 1, t) if ok else (None, 0, t)
        for cmd in cmds:
            if cmd.kind in ("pen_up", "hand_lost"):
                if cmd.kind == "pen_up":
                    assert open_
                open_ = False
            elif cmd.kind == "pen":
                assert open_ and cmd.gesture in ("one", "two")
            else:
                long = cmd.kind in cfg.long_hold_kinds
                assert cmd.gesture == run_g and cmd.confidence >= cfg.enter_confidence
                assert run_n >= (cfg.long_hold_frames if long else cfg.hold_frames)
                assert t - run_t0 >= (cfg.long_hold_s if long else cfg.hold_s) - 1e-9
                open_ = cmd.kind in ("draw", "erase")
        assert rec.stroke_open == open_


def _rejected(active: str, p_active: float, other: str, p_other: float) -> GestureReading:
    """A frame the classifier's reject rule read as `none` (its most probable gesture was below
    the threshold), with the probabilities it saw."""
    probs = {"none": 1.0 - p_active - p_other, active: p_active, other: p_other}
    return GestureReading("none", 1.0 - max(p_active, p_other), probs)


def test_a_rejected_frame_of_the_held_gesture_keeps_the_stroke(rec_clock, hand):
    rec, clock = rec_clock
    cmds = run(rec, clock, [("one", 0.99)] * 12, hand)
    assert cmds[0].kind == "draw" and rec.stroke_open
    out = []
    for _ in range(30):   # "one" most probable at 0.7, below a 0.89 reject threshold
        clock.t += DT
        out += rec.update(_rejected("one", 0.7, "five", 0.2), hand)
    assert [c.kind for c in out] == ["pen"] * 30 and rec.active_gesture == "one"
    for _ in range(3):    # the same frames with another gesture most probable: released
        clock.t += DT
        out += rec.update(_rejected("one", 0.3, "five", 0.6), hand)
    assert out[-1].kind == "pen_up" and rec.active_gesture is None


def test_a_rejected_frame_never_starts_a_command(rec_clock, hand):
    rec, clock = rec_clock
    out = []
    for _ in range(90):   # thumbs up most probable at 0.88, rejected: no take-off
        clock.t += DT
        out += rec.update(_rejected("thumbs up", 0.88, "five", 0.05), hand)
    assert out == [] and rec.active_gesture is None
    run(rec, clock, [("one", 0.99)] * 12, hand)
    assert rec.stroke_open
    for _ in range(3):    # nor does a rejected frame keep the held gesture below `stay` (0.6)
        clock.t += DT
        out += rec.update(_rejected("one", 0.5, "five", 0.1), hand)
    assert [c.kind for c in out] == ["pen_up"] and rec.active_gesture is None
