"""The battery margin check (mission.safety.flight_time_s / check_battery) and its place in
plan summaries and `dronepaint plan`."""

from __future__ import annotations

import json

import numpy as np
import pytest

from mission.config import PlanConfig, SafetyLimits
from mission.errors import PlanError, SafetyError
from mission.geo import enu_to_geodetic
from mission.model import MissionItem
from mission.pipeline import plan_missions
from mission.safety import check_battery, flight_time_s
from tests.mission.helpers import ORIGIN, SQUARE_ENU, timed

REL = 6  # MAV_FRAME_GLOBAL_RELATIVE_ALT_INT


def _at(seq: int, command: int, enu, frame: int = REL, **kw) -> MissionItem:
    lat, lon, alt = enu_to_geodetic(np.asarray([enu], float), ORIGIN)
    z = float(enu[2]) if frame == REL else float(alt[0])
    return MissionItem(seq, frame, command, x=round(float(lat[0]) * 1e7),
                       y=round(float(lon[0]) * 1e7), z=z, **kw)


def _items(end_command: int = 21, frame: int = REL) -> list[MissionItem]:
    """Take off to 10 m, 2 m/s, waypoints 20 m north then 30 m east of that, then end."""
    return [
        MissionItem(0, frame, 22, z=10.0 if frame == REL else ORIGIN.alt_amsl_m + 10.0),
        MissionItem(1, 2, 178, param1=1, param2=2.0, param3=-1),
        _at(2, 16, (0, 20, 10), frame),
        _at(3, 16, (30, 20, 10), frame),
        MissionItem(4, frame, end_command) if end_command == 20 else _at(4, 21, (30, 20, 0), frame),
    ]


LIM = SafetyLimits()


@pytest.mark.parametrize("frame", [REL, 5])
def test_phases_take_off_transit_land(frame):
    ph = flight_time_s(_items(frame=frame), ORIGIN, 100.0, LIM, cruise_speed_m_s=1.0)
    assert ph["takeoff"] == pytest.approx(10 / 1.5, abs=0.01)
    assert ph["transit"] == pytest.approx(20 / 2.0, abs=0.01)  # straight up-to-first at 2 m/s
    assert ph["painting"] == 100.0
    assert ph["end_action"] == "land"
    assert ph["end"] == pytest.approx(10 / 0.7, abs=0.01)  # lands straight below
    assert ph["total"] == pytest.approx(10 / 1.5 + 10 + 100 + 10 / 0.7, abs=0.02)


def test_rtl_climbs_to_return_altitude_flies_home_descends():
    ph = flight_time_s(_items(end_command=20), ORIGIN, 0.0, LIM, cruise_speed_m_s=1.0)
    dist_home = float(np.hypot(30, 20))
    assert ph["end_action"] == "rtl"
    assert ph["end"] == pytest.approx((60 - 10) / 1.5 + dist_home / 2.0 + 60 / 0.7, abs=0.02)
    low = SafetyLimits(rtl_return_alt_m=5.0)  # already above it: no climb, descend from 10 m
    ph = flight_time_s(_items(end_command=20), ORIGIN, 0.0, low, cruise_speed_m_s=1.0)
    assert ph["end"] == pytest.approx(dist_home / 2.0 + 10 / 0.7, abs=0.02)


def test_hold_end_adds_nothing_and_no_takeoff_no_climb():
    items = _items()[1:4]  # no take-off, no end item
    ph = flight_time_s(items, ORIGIN, 42.0, LIM, cruise_speed_m_s=1.0)
    assert (ph["takeoff"], ph["transit"], ph["end"], ph["end_action"]) == (0, 0, 0, "hold")
    assert ph["total"] == 42.0


def test_check_battery_pass_fail_and_charge():
    phases = {"takeoff": 5.0, "transit": 5.0, "painting": 590.0, "end": 20.0,
              "end_action": "land", "total": 620.0}
    res = check_battery(1, phases, LIM)  # full: 900 * 0.75 = 675 s usable
    assert res["ok"] and res["value"] == 620.0 and res["limit"] == 675.0
    assert res["charge_frac"] == 1.0 and res["phases_s"]["painting"] == 590.0
    with pytest.raises(SafetyError) as ei:
        check_battery(3, phases, LIM, charge_frac=0.9)  # 900 * 0.65 = 585 s < 620 s
    e = ei.value
    assert (e.check, e.vehicle_id, e.value, e.limit) == ("battery", 3, 620.0, pytest.approx(585.0))
    assert "vehicle 3" in str(e) and "620 s" in str(e) and "585 s" in str(e) and "90%" in str(e)
    with pytest.raises(SafetyError, match="leaves 0 s"):  # below the reserve: nothing usable
        check_battery(1, {**phases, "total": 1.0}, LIM, charge_frac=0.2)
    with pytest.raises(SafetyError, match="not a fraction"):
        check_battery(1, phases, LIM, charge_frac=1.5)
    assert check_battery(1, phases, SafetyLimits(battery_reserve_frac=0.0), 0.7)["limit"] == 630


@pytest.mark.parametrize("kw", [{"endurance_s": 0.0}, {"battery_reserve_frac": 1.0},
                                {"battery_reserve_frac": -0.1}, {"descent_speed_m_s": 0.0}])
def test_bad_limits_are_rejected(kw):
    with pytest.raises(PlanError, match=next(iter(kw))):
        SafetyLimits(**kw)


def test_plan_summary_has_battery_and_short_endurance_fails():
    cfg = PlanConfig(origin=ORIGIN)
    traj = timed(SQUARE_ENU)
    res = plan_missions([traj], cfg)
    bat = res.summary["checks"]["vehicle_1"]["battery"]
    assert bat["ok"] and bat["limit"] == 675.0 and bat["value"] >= traj.duration_s
    ph = bat["phases_s"]
    assert ph["end_action"] == "land" and ph["takeoff"] > 0
    assert bat["value"] == pytest.approx(ph["takeoff"] + ph["transit"] + ph["painting"]
                                         + ph["end"], abs=0.01)
    short = cfg.with_(limits=SafetyLimits(endurance_s=bat["value"] / 0.75 * 0.95))
    with pytest.raises(SafetyError) as ei:
        plan_missions([traj], short)
    assert ei.value.check == "battery" and ei.value.vehicle_id == 1


def test_plan_cli_battery_options(tmp_path, capsys):
    from gcs_plugin.cli.main import main
    from tests.conftest import REPO

    drawing = REPO / "mission" / "examples" / "square_circle.json"
    origin = "47.397742,8.545594,488"
    out = tmp_path / "p"
    assert main(["plan", str(drawing), "--origin", origin, "--out", str(out),
                 "--endurance-s", "600", "--battery-reserve", "0.3"]) == 0
    bat = json.loads((out / "summary.json").read_text())["checks"]["vehicle_1"]["battery"]
    assert (bat["endurance_s"], bat["reserve_frac"], bat["limit"]) == (600.0, 0.3, 420.0)
    assert f"battery: flight {bat['value']:.0f} s of 420 s usable" in capsys.readouterr().out
    out2 = tmp_path / "q"
    assert main(["plan", str(drawing), "--origin", origin, "--out", str(out2),
                 "--endurance-s", "20"]) == 2
    assert "battery margin too small" in capsys.readouterr().err
    assert not out2.exists()  # nothing half-written
    assert main(["plan", str(drawing), "--origin", origin, "--out", str(out2),
                 "--battery-reserve", "1"]) == 2
    assert "--battery-reserve" in capsys.readouterr().err
