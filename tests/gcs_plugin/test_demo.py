"""The demo end to end, short form: 2 simulated vehicles, one square with a slip erased.

Real parts all the way: synthesized hands → trained classifier → recognizer → session →
mission pipeline → swarm planner → MAVSDK links → in-process simulated PX4 fleet (UDP loopback,
free ports), flown in offboard mode at 1 m/s.
"""

from __future__ import annotations

import asyncio
import json

import numpy as np
import pytest

from gcs_plugin.demo.config import DemoConfig
from gcs_plugin.demo.report import table_rows
from gcs_plugin.demo.show import run_demo
from gcs_plugin.operator.journal import read_journal, replay
from gcs_plugin.operator.session import SessionState

pytestmark = pytest.mark.timeout(200)


def test_demo_short_form(tmp_path):
    cfg = DemoConfig(vehicles=2, shapes=("square",), seed=3)
    lines: list[str] = []
    result = asyncio.run(run_demo(cfg, tmp_path, lines.append))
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
    # the session went through the whole show and its journal replays to the same drawing
    s = result.session
    assert s.state is SessionState.LANDED and len(s.flown) == 1
    events = read_journal(tmp_path / "session.jsonl").events
    kinds = [e["kind"] for e in events if e["type"] == "command"]
    assert {"takeoff", "draw", "pen", "pen_up", "erase", "confirm", "land"} <= set(kinds)
    again = replay(events)
    assert again.state is SessionState.LANDED
    np.testing.assert_array_equal(again.flown[0].strokes[0].points_px,
                                  s.flown[0].strokes[0].points_px)
    assert len(s.flown[0].strokes) == 1  # the slip was erased
    assert any("painting" in m for m in lines)
