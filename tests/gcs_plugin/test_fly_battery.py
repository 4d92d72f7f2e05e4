"""`dronepaint fly`'s pre-arm battery check: a simulated vehicle with a low battery is refused
(reported in fly_summary.json, never armed) while the other one flies."""

from __future__ import annotations

import csv
import json

import pytest

from gcs_plugin.cli.main import main
from tests.gcs_plugin.sim_helpers import FleetThread

pytestmark = pytest.mark.timeout(60)

ORIGIN = "47.397742,8.545594,488"


def _plan(tmp_path, *extra):
    drawing = tmp_path / "line.json"
    drawing.write_text(json.dumps({"image_size_px": [640, 480], "strokes": [
        {"t_s": [0, 0.5, 1.0], "points_px": [[220, 300], [320, 300], [420, 300]]}]}))
    out = tmp_path / "plan"
    assert main(["plan", str(drawing), "--origin", ORIGIN, "--out", str(out), "--vehicles", "2",
                 "--speed", "2", "--canvas-width", "3", "--base-alt", "3", *extra]) == 0
    home = json.loads((out / "vehicle_1.plan").read_text())["mission"]["plannedHomePosition"]
    return out, tuple(home)


def test_low_battery_vehicle_is_refused_other_flies(tmp_path, capsys):
    plan_dir, home = _plan(tmp_path)
    log = tmp_path / "log"
    # 200 s endurance, 25 % reserve: vehicle 1 (full) has 150 s for a ~11 s flight; vehicle 2
    # at 27 % has 200 * (0.27 - 0.25) = 4 s and must stay on the ground.
    with FleetThread(2, origin=home, spacing_m=8.0, speedup=5.0,
                     faults="2:battery=0.27@0") as ft:
        code = main(["fly", str(plan_dir), "--connect", ",".join(ft.urls()), "--land-at-end",
                     "--no-tune", "--corridor", "1", "--endurance-s", "200",
                     "--battery-reserve", "0.25",
                     "--log", str(log)])
        ap2 = ft.fleet.vehicles[1].autopilot
        v2_charge = ap2.battery_remaining_frac
    err = capsys.readouterr().err
    assert code == 1
    summary = json.loads((log / "fly_summary.json").read_text())
    assert summary["failed"] == ["px4:2"]
    v1, v2 = sorted(summary["vehicles"], key=lambda v: v["id"])
    assert v2["ok"] is False and v2["reason"].startswith("battery check:"), v2
    assert "battery margin too small" in v2["reason"] and "27%" in v2["reason"], v2
    assert v2["battery"]["ok"] is False
    assert v2["battery"]["remaining_frac"] == pytest.approx(0.27, abs=0.01)
    assert v2["battery"]["available_s"] == pytest.approx(4.0, abs=1.0)
    assert v2["battery"]["required_s"] > v2["battery"]["available_s"]
    assert v2["items_reached"] == 0 and v2_charge == pytest.approx(0.27, abs=0.01)
    # never armed: every recorded sample of vehicle 2 is disarmed and on the ground
    rows = list(csv.DictReader((log / "flight_2.csv").open()))
    assert rows and all(r["armed"] in ("0", "") and r["in_air"] in ("0", "") for r in rows)
    assert "vehicle 2" in err and "FAILED" in err
    assert v1["ok"] is True and v1["state"] == "finished", v1
    assert v1["battery"]["ok"] is True and v1["battery"]["remaining_frac"] > 0.9
    assert v1["battery"]["required_s"] < v1["battery"]["available_s"]
    assert v1["items_reached"] == v1["items_total"]


def test_fly_rejects_bad_battery_options(tmp_path):
    plan_dir, _ = _plan(tmp_path)
    assert main(["fly", str(plan_dir), "--ports", "1", "--battery-reserve", "1.0"]) == 2
    assert main(["fly", str(plan_dir), "--ports", "1", "--endurance-s", "-5"]) == 2


def test_unknown_charge_vehicle_flies_unchecked(tmp_path):
    # Vehicle 2 does not estimate its charge (SYS_STATUS / BATTERY_STATUS battery_remaining -1,
    # as an airframe without a calibrated battery monitor): its check cannot be made, so it is
    # recorded unchecked with its voltage and the vehicle arms and flies like vehicle 1.
    plan_dir, home = _plan(tmp_path)
    log = tmp_path / "log"
    with FleetThread(2, origin=home, spacing_m=8.0, speedup=5.0,
                     faults="2:battery_unknown") as ft:
        code = main(["fly", str(plan_dir), "--connect", ",".join(ft.urls()), "--land-at-end",
                     "--no-tune", "--corridor", "1", "--endurance-s", "200",
                     "--battery-reserve", "0.25",
                     "--log", str(log)])
    assert code == 0
    summary = json.loads((log / "fly_summary.json").read_text())
    assert summary["failed"] == []
    v1, v2 = sorted(summary["vehicles"], key=lambda v: v["id"])
    assert v1["battery"]["checked"] is True and v1["battery"]["ok"] is True
    bat = v2["battery"]
    assert bat["checked"] is False and bat["remaining_frac"] is None, bat
    assert "ok" not in bat and "available_s" not in bat
    assert 14.0 < bat["voltage_v"] < 17.0
    assert bat["required_s"] == pytest.approx(v1["battery"]["required_s"], abs=2.0)
    assert v2["ok"] is True and v2["state"] == "finished", v2
    assert v2["items_reached"] == v2["items_total"]
    rows = list(csv.DictReader((log / "flight_2.csv").open()))
    assert any(r["armed"] == "1" for r in rows) and any(r["in_air"] == "1" for r in rows)
