"""Labelled rows replayed as a stream through the command recognizer (gesture.stream_eval)."""

import json
from collections import Counter

import numpy as np
import pytest

from gcs_plugin.cli.main import main
from gesture.classifier import GestureClassifier
from gesture.commands import CommandRecognizer
from gesture.datasets import CLASSES, LandmarkSet, read_landmark_csv
from gesture.stream_eval import replay_as_stream
from tests.gesture.helpers import GESTURE_DATA

KZ = GESTURE_DATA / "kazuhito_format_keypoints.csv"
SAFETY = ("takeoff", "confirm", "land")


@pytest.fixture(scope="module")
def webcam():
    return read_landmark_csv(KZ)


def _take(data: LandmarkSet, label: str, n: int) -> LandmarkSet:
    rows = np.flatnonzero(data.labels == label)[:n]
    return data.subset(rows)


def _onehot(labels, conf=0.97):
    p = np.full((len(labels), len(CLASSES)), (1 - conf) / (len(CLASSES) - 1))
    p[np.arange(len(labels)), [CLASSES.index(lab) for lab in labels]] = conf
    return p


def test_a_flicker_fires_nothing_and_a_held_wrong_gesture_is_a_false_command(webcam):
    take = _take(webcam, "one", 120)  # 4 s of pointer frames
    read = ["one"] * 120
    read[60] = "thumbs up"            # one wrong frame: no take-off
    rep = replay_as_stream(take, _onehot(read))
    assert rep.right_commands == {"draw": 1} and rep.n_false == 0
    read[40:80] = ["rock"] * 40       # 1.3 s of rock held: a (false) land
    rep = replay_as_stream(take, _onehot(read))
    assert rep.false_commands == {("one", "land"): 1}
    assert rep.right_commands == {"draw": 2}  # the stroke resumes after it
    assert rep.takes == 1 and rep.frames == 120


def test_each_take_starts_with_the_hand_away(webcam):
    data = LandmarkSet.concat([_take(webcam, "okay", 40), _take(webcam, "two", 40)])
    rep = replay_as_stream(data, _onehot(["okay"] * 40 + ["two"] * 40))
    assert rep.takes == 2 and rep.right_commands == {"confirm": 1, "erase": 1}
    assert rep.duration_s == pytest.approx((80 + 60) / 30)


def test_probs_must_match_the_rows(webcam):
    with pytest.raises(ValueError, match="shape"):
        replay_as_stream(_take(webcam, "one", 5), np.zeros((4, len(CLASSES))))


def _takes_per_label(data: LandmarkSet) -> Counter:
    """Takes (runs of one source, person, source label) per label, as stream_eval cuts them."""
    keys = list(zip(data.source, data.group, data.orig_label, data.labels, strict=True))
    return Counter(str(k[3]) for i, k in enumerate(keys) if i == 0 or k != keys[i - 1])


def test_real_webcam_recordings_give_no_false_command_and_one_per_held_take(webcam):
    """All 6463 real webcam frames (3.6 min at 30 FPS, 14 takes by 5 people) through the
    committed model and the default recognizer: a fixed stream and a fixed model, so the
    count is exact. Measured: no false command at all (80 % of the rows were trained on; out
    of fold one false `draw` in a fist take was measured), and each take of a one-shot gesture
    (take-off, confirm, land, erase) fires its command exactly once."""
    rep = replay_as_stream(webcam, GestureClassifier.load_default().probs_from_points(
        webcam.points))
    assert rep.false_commands == {}
    mapping = CommandRecognizer().config.mapping
    takes = _takes_per_label(webcam)
    assert sum(takes.values()) == rep.takes == 14
    one_shot = {mapping[lab]: n for lab, n in takes.items()
                if lab in mapping and mapping[lab] in (*SAFETY, "erase")}
    assert one_shot == {"takeoff": 2, "confirm": 1, "land": 1, "erase": 4}  # the file's takes
    assert {k: rep.right_commands.get(k, 0) for k in one_shot} == one_shot
    assert rep.right_commands.get("draw", 0) >= takes["one"]


def test_cli_eval_commands_reports_the_stream(capsys):
    assert main(["gesture", "eval", "--landmarks", str(KZ), "--commands"]) == 0
    out = capsys.readouterr().out
    assert "as a 30 FPS stream" in out
    rep = json.loads(out.strip().splitlines()[-1])["commands"]
    assert rep["frames"] == 6463 and rep["n_false"] == 0  # exact: see the test above



def test_cli_eval_commands_bad_config_exits_2_before_any_work(tmp_path, capsys):
    bad = tmp_path / "c.toml"
    bad.write_text("x\n[[bad")
    argv = ["gesture", "eval", "--landmarks", str(KZ), "--commands"]
    assert main([*argv, "--commands-config", str(bad)]) == 2
    captured = capsys.readouterr()
    assert "invalid TOML" in captured.err and "accuracy" not in captured.out
    assert main([*argv[:-1], "--commands-config", str(bad)]) == 2
    assert "needs --commands" in capsys.readouterr().err


@pytest.mark.slow
def test_an_operator_never_seen_in_training_gets_no_false_command():
    """One training (about 30 s) without Kazuhito's 4450 frames: 84 % of them are then read
    right frame by frame (202 of his fists as thumbs up), yet streamed through the recognizer
    they fire no false command at all: the wrong readings are neither confident nor held."""
    from gesture.cross_validation import leave_one_out
    from gesture.datasets import read_shared_data
    from gesture.training import TrainConfig

    data, _ = read_shared_data(GESTURE_DATA)
    meta = GestureClassifier.load_default().metadata
    cfg = TrainConfig.from_json(meta["config"])
    mask = data.group == "Kazuhito Takahashi"
    out = leave_one_out(data, cfg, units=[("k", mask)], keep_probs=True)["k"]
    rep = replay_as_stream(data.subset(mask), out["probs"])
    assert rep.n_false == 0
    assert rep.right_commands.get("draw", 0) >= 1
