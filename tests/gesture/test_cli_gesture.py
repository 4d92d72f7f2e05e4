import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from gcs_plugin.cli.main import main
from tests.gesture.helpers import GESTURE_DATA, PHOTOS

#: the installed entry point, run as a user runs it (README: `dronepaint gesture ...`)
DRONEPAINT = str(Path(sys.executable).parent / "dronepaint")


def _subset_csv(src, dst, n):
    lines = src.read_text().splitlines()
    dst.write_text("\n".join(lines[: n + 1]) + "\n")


def test_eval_prints_report_and_json_last_line(capsys):
    assert main(["gesture", "eval", "--landmarks",
                 str(GESTURE_DATA / "hagrid512_landmarks_trainval.csv")]) == 0
    out = capsys.readouterr().out.strip().splitlines()
    assert out[0].startswith("accuracy")
    assert any(line.startswith("confusion") for line in out)
    rep = json.loads(out[-1])
    # measured 0.976 (664 of the rows trained on): the reject floor (0.89) reads 17 gesture rows
    # of p < 0.89 as none; 0.984 without it (README "Held out by person")
    assert rep["n"] == 748 and rep["accuracy"] > 0.97
    assert set(rep["per_class"]) >= {"none", "one", "three", "four", "thumbs up"}
    assert rep["per_class"]["three"]["support"] == 153
    assert sum(map(sum, rep["confusion"])) == 748


def test_eval_2d_wrist_relative_rows(tmp_path, capsys):
    p = tmp_path / "kz.csv"
    _subset_csv(GESTURE_DATA / "kazuhito_format_keypoints.csv", p, 50)
    assert main(["gesture", "eval", "--landmarks", str(p)]) == 0
    rep = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert rep["n"] == 50 and rep["accuracy"] > 0.9


def test_classify_landmarks_one_json_line_per_row(tmp_path, capsys):
    p = tmp_path / "h.csv"
    _subset_csv(GESTURE_DATA / "hagrid512_landmarks_trainval.csv", p, 5)
    assert main(["gesture", "classify", "--landmarks", str(p)]) == 0
    lines = [json.loads(s) for s in capsys.readouterr().out.strip().splitlines()]
    assert len(lines) == 5
    assert all(set(r) >= {"input", "hand_found", "gesture", "confidence"} for r in lines)


def test_classify_images():
    names = ["rock.png", "like.png"]
    r = subprocess.run([DRONEPAINT, "gesture", "classify",
                        *[str(GESTURE_DATA / "images" / n) for n in names]],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    lines = [json.loads(s) for s in r.stdout.strip().splitlines()]
    assert [r["gesture"] for r in lines] == [PHOTOS[n] for n in names]
    assert all(r["hand_found"] and 0 < r["confidence"] <= 1 for r in lines)


@pytest.mark.parametrize("argv, msg", [
    (["gesture", "classify"], "give IMAGE"),
    (["gesture", "classify", "missing.png"], "image not found"),
    (["gesture", "eval", "--landmarks", "missing.csv"], "cannot open"),
])
def test_bad_input_exits_2(argv, msg, capsys):
    assert main(argv) == 2
    assert msg in capsys.readouterr().err


def test_eval_wrong_columns_exits_2(tmp_path, capsys):
    p = tmp_path / "bad.csv"
    p.write_text("label8,x0,y0\none,0,0\n")
    assert main(["gesture", "eval", "--landmarks", str(p)]) == 2
    assert "missing column" in capsys.readouterr().err


def test_train_writes_model_and_metadata_and_eval_scores_it(tmp_path):
    from gesture.classifier import GestureClassifier
    from gesture.datasets import read_landmark_csv

    out = tmp_path / "m.pt"
    r = subprocess.run([DRONEPAINT, "gesture", "train", "--data", str(GESTURE_DATA), "--out",
                        str(out), "--epochs", "3"], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    meta = json.loads(out.with_suffix(".json").read_text())
    assert len(meta["data_files"]) == 4 and meta["config"]["epochs"] == 3
    assert set(meta["reject_thresholds"]) == set(meta["classes"])
    # 3 epochs only: measured 0.77 after the reject floor (0.8+ before it), the most common
    # validation class (none) alone is 0.35
    assert meta["metrics_validation"]["accuracy"] > 0.7
    csv_path = GESTURE_DATA / "hagrid512_landmarks_trainval.csv"
    r = subprocess.run([DRONEPAINT, "gesture", "eval", "--model", str(out), "--landmarks",
                        str(csv_path)], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    rep = json.loads(r.stdout.strip().splitlines()[-1])
    # what eval reports is the trained file's own decisions on those rows, counted here
    data = read_landmark_csv(csv_path)
    pred = GestureClassifier.load(out).predict_points(data.points)
    assert rep["n"] == len(data) == 748
    assert rep["accuracy"] == pytest.approx(float(np.mean(pred == data.label_idx())), abs=1e-12)


def test_record_a_video_then_replay(tmp_path):
    import cv2

    from gesture.sources import read_recording

    img = cv2.imread(str(GESTURE_DATA / "images" / "palm.png"))
    frame = cv2.copyMakeBorder(img, 90, 90, 170, 170, cv2.BORDER_REPLICATE)
    path = tmp_path / "v.avi"
    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 30.0, (640, 480))
    for i in range(6):
        w.write(np.roll(frame, 4 * i, axis=1) if i < 4 else np.zeros_like(frame))
    w.release()
    out = tmp_path / "r.jsonl"
    r = subprocess.run([DRONEPAINT, "gesture", "record", "--video", str(path), "--out", str(out)],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["frames"] == 6
    rec = list(read_recording(out))
    assert [len(h) for _, h in rec] == [1, 1, 1, 1, 0, 0]
    assert rec[1][0] > rec[0][0]


def test_record_missing_camera_exits_2(tmp_path, capsys):
    assert main(["gesture", "record", "--camera", "61", "--out", str(tmp_path / "r.jsonl")]) == 2
    assert "camera index 61" in capsys.readouterr().err


def test_eval_streams_prints_false_commands_per_minute_beside_accuracy(tmp_path):
    """As a user runs it: `dronepaint gesture eval --streams` on the relaxed hands and HaGRID's
    gestures, judged from its output."""
    import subprocess
    import sys
    from pathlib import Path

    exe = Path(sys.executable).parent / "dronepaint"
    r = subprocess.run([str(exe), "gesture", "eval", "--landmarks",
                        str(GESTURE_DATA / "hagrid_no_gesture_train.csv"),
                        str(GESTURE_DATA / "hagrid512_landmarks_trainval.csv"),
                        "--streams", "--stream-minutes", "1"],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    lines = r.stdout.strip().splitlines()
    assert lines[0].startswith("accuracy")
    assert any(line.startswith("relaxed stream (") and "per minute" in line for line in lines)
    assert any(line.startswith("spliced stream (") for line in lines)
    rep = json.loads(lines[-1])
    assert rep["n"] == 229 + 748 and rep["n_negative"] == 229 + 72
    for kind in ("relaxed", "spliced"):
        s = rep["streams"][kind]
        assert s["minutes"] > 0.8 and s["false_per_min"] == pytest.approx(
            s["n_false"] / s["minutes"], abs=1e-3)
    assert rep["streams"]["spliced"]["intended_commands"] > 0
    assert rep["streams"]["relaxed"]["intended_commands"] == 0
    assert set(rep["reject_thresholds"]) == set(rep["per_class"])


def test_eval_streams_without_negative_rows_exits_2(tmp_path, capsys):
    p = tmp_path / "g.csv"
    lines = (GESTURE_DATA / "hagrid512_landmarks_trainval.csv").read_text().splitlines()
    head = lines[0].split(",")
    lab = head.index("label8")
    ones = [ln for ln in lines[1:] if ln.split(",")[lab] == "one"][:5]
    p.write_text("\n".join([lines[0], *ones]) + "\n")
    assert main(["gesture", "eval", "--landmarks", str(p), "--streams"]) == 2
    assert "no relaxed-hand or `none` rows" in capsys.readouterr().err
