"""The demo end to end, short form: 2 simulated vehicles, one square with a slip erased, run as
a user runs it (`dronepaint demo` in a subprocess); then `dronepaint eval` and `dronepaint replay`
on the journal it wrote, each checked against the journal itself.

Real parts all the way: synthesized hands → trained classifier → recognizer → session →
mission pipeline → swarm planner → MAVSDK links → in-process simulated PX4 fleet (UDP loopback,
free ports), flown in offboard mode at 1 m/s.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from gcs_plugin.demo.config import DemoConfig
from gcs_plugin.demo.report import table_rows
from gcs_plugin.operator.journal import read_journal, replay
from gcs_plugin.operator.session import SessionState
from tests.geometry_oracle import distance_to_polyline

pytestmark = pytest.mark.timeout(200)
DRONEPAINT = str(Path(sys.executable).parent / "dronepaint")
CFG = DemoConfig(vehicles=2, shapes=("square",), seed=3)  # what the command line below asks


@pytest.fixture(scope="module")
def demo(tmp_path_factory) -> tuple[Path, subprocess.CompletedProcess]:
    out = tmp_path_factory.mktemp("demo")
    r = subprocess.run([DRONEPAINT, "demo", "--vehicles", "2", "--shapes", "square", "--seed",
                        "3", "--out", str(out)], capture_output=True, text=True, timeout=190)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    return out, r


def _journal_lines(path: Path) -> list[dict]:
    """The journal read as plain JSON lines (not through the journal module)."""
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def _confirmed_stroke_px(events: list[dict]) -> np.ndarray:
    (confirm,) = [e for e in events if e["type"] == "confirm"]
    (stroke,) = confirm["drawing"]["strokes"]
    return np.array(stroke["points_px"], dtype=float)


def test_demo_short_form(demo):
    tmp_path, run = demo
    cfg = CFG
    rep = json.loads((tmp_path / "report.json").read_text())
    assert (tmp_path / "report.png").stat().st_size > 10_000
    assert rep["vehicles"] == 2 and rep["speed_m_s"] == 1.0 and rep["mode"] == "offboard"
    sq = rep["shapes"]["square"]
    d, f = sq["drawn_vs_target"], sq["flown_vs_processed"]
    for stats in (d, f):
        assert set(stats) >= {"max_cm", "mean_cm", "rmse_cm", "n", "time_s"}
        assert 0 < stats["mean_cm"] <= stats["rmse_cm"] <= stats["max_cm"]
    # the virtual operator is a steady hand: a few cm from the target, taking a few seconds
    assert d["mean_cm"] < 5.0 and d["max_cm"] < 15.0
    perimeter_px = 4 * cfg.shape_size_px
    assert d["time_s"] == pytest.approx(perimeter_px / cfg.hand_speed_px_s, rel=0.25)
    # the fidelity goal at 1 m/s, for every drone
    assert f["mean_cm"] <= 3.0 and f["max_cm"] <= 10.0, sq["per_vehicle"]
    assert len(sq["per_vehicle"]) == 2
    side_m = cfg.shape_size_px * cfg.canvas_width_m / 640
    # at cruise speed it would take 4 sides / speed; stopping at the corners (rest to rest, as
    # PX4 needs) makes it longer, but not without bound
    assert 4 * side_m / cfg.speed_m_s <= f["time_s"] <= 3 * 4 * side_m / cfg.speed_m_s
    assert rep["plan"]["min_separation_m"] >= rep["plan"]["min_separation_limit_m"]
    assert table_rows(rep)[0][0] == "square"
    assert "square" in run.stdout and json.loads(run.stdout.strip().splitlines()[-1])["shapes"]
    # the session went through the whole show and its journal replays to the same drawing
    events = read_journal(tmp_path / "session.jsonl").events
    kinds = [e["kind"] for e in events if e["type"] == "command"]
    assert {"takeoff", "draw", "pen", "pen_up", "erase", "confirm", "land"} <= set(kinds)
    again = replay(events)
    assert again.state is SessionState.LANDED and len(again.flown) == 1
    np.testing.assert_array_equal(again.flown[0].strokes[0].points_px,
                                  _confirmed_stroke_px(_journal_lines(tmp_path / "session.jsonl")))
    assert len(again.flown[0].strokes) == 1  # the slip was erased
    # a flight record per vehicle
    assert len(list(tmp_path.glob("flight_px4_*.csv"))) == 2


def test_eval_of_the_demo_journal_is_each_point_s_distance_to_the_shown_target(demo, tmp_path):
    """`dronepaint eval JOURNAL --target square`: the stroke's distance to the square the
    session showed (`meta.targets`), measured here from the journal's lines with the test
    geometry, in canvas centimetres."""
    out, _ = demo
    journal = out / "session.jsonl"
    r = subprocess.run([DRONEPAINT, "eval", str(journal), "--target", "square", "--plot",
                        str(tmp_path / "eval.png")], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    (trial,) = json.loads(r.stdout.strip().splitlines()[-1])["trials"]
    events = _journal_lines(journal)
    meta = next(e for e in events if e["type"] == "session_start")["meta"]
    (target,) = meta["targets"]
    assert target["shape"] == "square"
    (cx, cy), h = target["center_px"], target["size_px"] / 2
    square = [(cx - h, cy - h), (cx + h, cy - h), (cx + h, cy + h), (cx - h, cy + h),
              (cx - h, cy - h)]
    pts = _confirmed_stroke_px(events)
    cm = distance_to_polyline(pts, square) * meta["canvas_width_m"] / 640 * 100
    assert trial["n"] == len(pts)
    assert trial["mean_cm"] == pytest.approx(cm.mean(), abs=1e-9)
    assert trial["max_cm"] == pytest.approx(cm.max(), abs=1e-9)
    assert trial["rmse_cm"] == pytest.approx(float(np.sqrt(np.mean(cm**2))), abs=1e-9)
    assert (tmp_path / "eval.png").stat().st_size > 5_000


def test_replay_of_the_demo_journal_writes_the_confirmed_drawing(demo, tmp_path):
    """`dronepaint replay JOURNAL --out DIR`: the drawing the operator confirmed, point for
    point, as a drawing file `dronepaint plan` takes."""
    out, _ = demo
    r = subprocess.run([DRONEPAINT, "replay", str(out / "session.jsonl"), "--out",
                        str(tmp_path)], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    summary = json.loads(r.stdout.strip().splitlines()[-1])
    assert summary["state"] == "landed" and summary["confirmed_drawings"] == 1
    (written,) = sorted(tmp_path.glob("drawing_*.json"))
    drawing = json.loads(written.read_text())
    (stroke,) = drawing["strokes"]
    events = _journal_lines(out / "session.jsonl")
    np.testing.assert_array_equal(np.array(stroke["points_px"]), _confirmed_stroke_px(events))
    assert drawing["image_size_px"] == [640, 480]
