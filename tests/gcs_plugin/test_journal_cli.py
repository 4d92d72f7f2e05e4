"""`dronepaint eval` and `dronepaint replay` on a real session journal (no vehicles needed)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from gcs_plugin.cli.main import main
from gcs_plugin.demo.virtual_operator import shape_path_px
from gcs_plugin.operator.commands import OperatorCommand
from gcs_plugin.operator.journal import Journal
from gcs_plugin.operator.session import Session

SIZE_PX = 160.0
TARGETS = [("square", (160.0, 220.0)), ("circle", (480.0, 220.0))]


def write_session(path, offset_px: float, rng: np.random.Generator) -> None:
    """An operator traces both targets, `offset_px` off to the right, with some jitter."""
    with Journal(path) as j:
        s = Session((640, 480), journal=j, meta={"targets": [
            {"shape": sh, "center_px": list(c), "size_px": SIZE_PX} for sh, c in TARGETS]})
        s.handle(OperatorCommand("takeoff", 0.0))
        t = 1.0
        for shape, c in TARGETS:
            for p in shape_path_px(shape, c, SIZE_PX)[::2]:
                q = p + np.array([offset_px, 0.0]) + rng.normal(0, 0.3, 2)
                s.handle(OperatorCommand("draw", t, (float(q[0]), float(q[1])), 0.5))
                t += 1 / 30
            s.handle(OperatorCommand("pen_up", t))
            t += 1.0
        s.handle(OperatorCommand("confirm", t))


def last_json(out: str) -> dict:
    return json.loads(out.strip().splitlines()[-1])


def test_eval_on_journals_matches_the_known_offset(tmp_path, capsys):
    rng = np.random.default_rng(0)
    paths = []
    for k, off in enumerate((3.0, 5.0, 4.0)):  # pixels; canvas 6 m / 640 px
        paths.append(tmp_path / f"s{k}.jsonl")
        write_session(paths[-1], off, rng)
    png = tmp_path / "eval.png"
    assert main(["eval", *map(str, paths), "--target", "circle", "--plot", str(png)]) == 0
    res = last_json(capsys.readouterr().out)
    cm_per_px = 600 / 640
    assert res["summary"]["trials"] == 3  # only the strokes traced over the circle
    means = [t["mean_cm"] for t in res["trials"]]
    # a circle shifted sideways by d: mean distance 2d/pi
    for m, off in zip(means, (3.0, 5.0, 4.0), strict=True):
        assert m == pytest.approx(2 * off * cm_per_px / np.pi, rel=0.15)
    lo, hi = res["summary"]["mean_ci95_cm"]
    assert lo < res["summary"]["mean_cm"] < hi
    assert png.stat().st_size > 5000
    # --fit recovers the shifted target: the errors become the jitter only
    assert main(["eval", str(paths[0]), "--target", "square", "--fit"]) == 0
    fitted = last_json(capsys.readouterr().out)
    assert fitted["summary"]["trials"] == 2 and fitted["trials"][0]["mean_cm"] < 1.0


def test_eval_bad_input(tmp_path, capsys):
    assert main(["eval", "--target", "square"]) == 2
    assert "give JOURNAL files" in capsys.readouterr().err
    bad = tmp_path / "t.json"
    bad.write_text('{"points": []}')
    write_session(tmp_path / "s.jsonl", 0.0, np.random.default_rng(1))
    assert main(["eval", str(tmp_path / "s.jsonl"), "--target", str(bad)]) == 2
    assert "polyline_px" in capsys.readouterr().err


def test_replay_cli_rebuilds_and_writes_drawings(tmp_path, capsys):
    path = tmp_path / "s.jsonl"
    write_session(path, 2.0, np.random.default_rng(2))
    with path.open("a") as f:
        f.write('{"type": "command", "kind": "dr')  # a write cut by a crash
    out_dir = tmp_path / "out"
    assert main(["replay", str(path), "--out", str(out_dir)]) == 0
    info = last_json(capsys.readouterr().out)
    assert info["truncated_tail"] and info["state"] == "confirmed"
    assert info["confirmed_drawings"] == 1 and info["written"] == ["drawing_0.json"]
    d = json.loads((out_dir / "drawing_0.json").read_text())
    assert len(d["strokes"]) == 2 and d["image_size_px"] == [640, 480]
    assert main(["replay", str(tmp_path / "missing.jsonl")]) == 2  # bad input, like any path
