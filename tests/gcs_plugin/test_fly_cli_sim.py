"""`dronepaint fly` end to end: `dronepaint plan` output flown by simulated vehicles."""

from __future__ import annotations

import csv
import json

import pytest

from gcs_plugin.cli.main import main
from tests.conftest import REPO
from tests.gcs_plugin.sim_helpers import FleetThread

pytestmark = pytest.mark.timeout(150)

EXAMPLE = REPO / "mission" / "examples" / "square_circle.json"
ORIGIN = "47.397742,8.545594,488"


def _plan(tmp_path, drawing, *extra) -> tuple:
    out = tmp_path / "plan"
    assert main(["plan", str(drawing), "--origin", ORIGIN, "--out", str(out), *extra]) == 0
    plan1 = json.loads((out / "vehicle_1.plan").read_text())
    home = plan1["mission"]["plannedHomePosition"]
    return out, tuple(home)


def test_fly_mission_mode_two_vehicles_one_rejects(tmp_path, capsys):
    plan_dir, home = _plan(tmp_path, EXAMPLE, "--vehicles", "2", "--speed", "2")
    log = tmp_path / "log"
    # Sim homes where the plan put them (line formation, 8 m apart, east of vehicle 1's home).
    speedup = 5.0
    with FleetThread(2, origin=home, spacing_m=8.0, speedup=speedup,
                     faults="2:reject_mission") as ft:
        code = main(["fly", str(plan_dir), "--connect", ",".join(ft.urls()), "--land-at-end",
                     "--log", str(log)])
        ap1 = ft.fleet.vehicles[0].autopilot
        restored = ap1.params.get("MPC_Z_V_AUTO_UP"), ap1.params.get("NAV_MC_ALT_RAD")
        landed = not ap1.armed
    err = capsys.readouterr().err
    assert code == 1
    summary = json.loads((log / "fly_summary.json").read_text())
    assert summary["mode"] == "mission" and summary["failed"] == ["px4:2"]
    v1, v2 = sorted(summary["vehicles"], key=lambda v: v["id"])
    assert v2["ok"] is False and "upload_mission" in v2["reason"] and "px4:2" in v2["reason"]
    assert "vehicle 2" in err and "FAILED" in err
    assert v1["ok"] is True and v1["state"] == "finished"
    assert v1["items_reached"] == v1["items_total"] > 20
    assert v1["deviation_samples"] > 50
    assert v1["deviation_mean_m"] < 0.3 and v1["deviation_max_m"] < 1.0, v1
    # Ground-station (wall) time; the simulated vehicles live `speedup` times faster.
    # time_vs_plan is against PX4's honest time (px4_stroke_time_s; ~1.03 here), not length /
    # speed (nominal_duration_s: the stops and speed caps make PX4 ~1.2x slower than that)
    assert v1["nominal_duration_s"] < v1["planned_duration_s"], v1
    assert 0.85 < v1["time_vs_plan"] * speedup < 1.3, v1
    assert v1["behind_schedule_max_s"] * speedup < 10.0, v1
    assert summary["start_spread_s"] == 0.0  # one vehicle started
    # The PX4 parameters set for the stroke were put back afterwards; land-at-end landed it.
    assert restored == (pytest.approx(3.0), pytest.approx(0.8))
    assert landed
    rows = list(csv.DictReader((log / "flight_1.csv").open()))
    assert len(rows) > 100
    assert {"t_unix_s", "lat_deg", "east_m", "flight_mode", "mission_current"} <= set(rows[0])
    assert any(r["flight_mode"] == "AUTO.MISSION" for r in rows)
    assert (log / "flight_2.csv").exists()


@pytest.mark.slow
def test_fly_offboard_mode_two_vehicles(tmp_path):
    drawing = tmp_path / "line.json"
    drawing.write_text(json.dumps({"image_size_px": [640, 480], "strokes": [
        {"t_s": [0, 0.5, 1.0, 1.5], "points_px": [[220, 300], [320, 300], [420, 300], [420, 200]]}
    ]}))
    plan_dir, home = _plan(tmp_path, drawing, "--vehicles", "2", "--speed", "1",
                           "--canvas-width", "4", "--base-alt", "4")
    log = tmp_path / "log"
    with FleetThread(2, origin=home, spacing_m=8.0, speedup=1.0) as _ft:
        code = main(["fly", str(plan_dir), "--connect", ",".join(_ft.urls()), "--mode",
                     "offboard", "--land-at-end", "--log", str(log)])
    summary = json.loads((log / "fly_summary.json").read_text())
    assert code == 0, summary
    assert summary["mode"] == "offboard"
    for v in summary["vehicles"]:
        assert v["ok"], v
        assert v["deviation_mean_m"] < 0.3, v
    assert summary["start_spread_s"] < 0.1
