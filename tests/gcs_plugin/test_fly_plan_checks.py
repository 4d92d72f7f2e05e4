"""`dronepaint fly` rejects a bad plan folder or a bad numeric option with exit 2 before it opens
any link (issue 14): the `.plan` files get `dronepaint plan`'s safety checks again."""

from __future__ import annotations

import json
import math
import shutil
import subprocess

import pytest

from gcs_plugin.cli.main import main
from sim_harness.ports import free_udp_ports
from tests.conftest import REPO

pytestmark = pytest.mark.timeout(60)

ORIGIN = "47.397742,8.545594,488"
DRAWING = REPO / "mission" / "examples" / "square_circle.json"
DRONEPAINT = REPO / ".venv" / "bin" / "dronepaint"


@pytest.fixture(scope="module")
def good_plan(tmp_path_factory):
    out = tmp_path_factory.mktemp("plan") / "plan"
    assert main(["plan", str(DRAWING), "--origin", ORIGIN, "--out", str(out),
                 "--vehicles", "2"]) == 0
    return out


def _edited(tmp_path, good_plan, edit) -> str:
    d = tmp_path / "plan"
    shutil.copytree(good_plan, d)
    f = d / "vehicle_2.plan"
    doc = json.loads(f.read_text())
    edit(doc["mission"])
    f.write_text(json.dumps(doc))
    return str(d)


def _first(m, command):
    return next(it for it in m["items"] if it["command"] == command)


def _set_alt(m, alt):
    _first(m, 16)["params"][6] = alt


def _set_nan_takeoff(m):
    _first(m, 22)["params"][6] = float("nan")  # json.dumps writes NaN (Python's extension)


def _set_far(m):
    _first(m, 16)["params"][4] = 47.4030  # ~580 m north of home


def _set_command(m, cmd):
    _first(m, 178)["command"] = cmd


def _set_speed(m, v):
    _first(m, 178)["params"][1] = v


def _set_hold_inf(m):
    _first(m, 16)["params"][0] = float("inf")


def _set_home_nan(m):
    m["plannedHomePosition"][2] = float("nan")


def _no_items(m):
    m["items"] = []


CASES = {
    "waypoint 500 m below sea level": (lambda m: _set_alt(m, -500.0), "item"),
    "waypoint below home": (lambda m: _set_alt(m, 488.2), "below the minimum 1 m"),
    "NaN take-off altitude": (_set_nan_takeoff, "altitude is nan"),
    "11 km from home": (_set_far, "distance from home"),
    "command PX4 refuses": (lambda m: _set_command(m, 999), "command 999"),
    "speed 1e9": (lambda m: _set_speed(m, 1e9), "exceeds the limit 5 m/s"),
    "infinite hold": (_set_hold_inf, "param1 is inf"),
    "NaN home altitude": (_set_home_nan, "home position"),
    "no items": (_no_items, "no mission items"),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_bad_plan_is_exit_2_before_connecting(tmp_path, good_plan, capsys, case):
    edit, words = CASES[case]
    plan_dir = _edited(tmp_path, good_plan, edit)
    port = free_udp_ports(1)[0]
    code = main(["fly", plan_dir, "--ports", str(port), "--log", str(tmp_path / "log")])
    err = capsys.readouterr().err
    assert code == 2, err
    assert "vehicle 2" in err and words in err, err
    assert not (tmp_path / "log").exists()  # nothing connected, nothing written


def test_waypoint_outside_the_plans_geofence_is_refused(tmp_path, good_plan, capsys):
    d = tmp_path / "plan"
    shutil.copytree(good_plan, d)
    f = d / "vehicle_1.plan"
    doc = json.loads(f.read_text())
    lat, lon = 47.3990, 8.5470  # a 20 m square ~140 m north-east of home: the stroke is outside
    doc["geoFence"]["polygons"] = [{"inclusion": True, "version": 1, "polygon": [
        [lat, lon], [lat + 2e-4, lon], [lat + 2e-4, lon + 3e-4], [lat, lon + 3e-4]]}]
    f.write_text(json.dumps(doc))
    code = main(["fly", str(d), "--ports", str(free_udp_ports(1)[0])])
    err = capsys.readouterr().err
    assert code == 2 and "vehicle 1" in err and "outside the geofence" in err, err


def test_the_unmodified_plan_passes_the_checks(good_plan):
    from gcs_plugin.cli.fly_plans import load_plans

    plans = load_plans(good_plan)
    assert sorted(plans) == [1, 2]
    assert all(math.isfinite(p.cruise_speed_m_s) for p in plans.values())


def test_garbage_plan_file_is_exit_2(tmp_path, good_plan, capsys):
    d = tmp_path / "plan"
    shutil.copytree(good_plan, d)
    (d / "vehicle_1.plan").write_bytes(b"\xff\xfe\x00garbage")
    assert main(["fly", str(d), "--ports", "14999"]) == 2
    (d / "vehicle_1.plan").write_text("[" * 100000 + "]" * 100000)
    assert main(["fly", str(d), "--ports", "14999"]) == 2


@pytest.mark.parametrize("flag,value", [
    ("--corridor", "nan"), ("--corridor", "0"), ("--corridor", "-1"), ("--corridor", "inf"),
    ("--timeout", "nan"), ("--timeout", "-1"), ("--timeout", "0"), ("--timeout", "inf"),
    ("--offboard-rate", "nan"), ("--start-lead", "nan"), ("--drag", "nan"),
    ("--abort-hold", "-1"), ("--abort-hold", "nan"), ("--endurance-s", "nan"),
    ("--battery-reserve", "nan"),
])
def test_bad_numeric_option_is_exit_2(good_plan, capsys, flag, value):
    assert main(["fly", str(good_plan), "--ports", "14999", flag, value]) == 2
    assert flag in capsys.readouterr().err


def test_cli_subprocess_refuses_nan_corridor_and_a_sunken_plan(tmp_path, good_plan):
    """As a user runs it: the installed command, exit 2 and a message, no traceback."""
    r = subprocess.run([str(DRONEPAINT), "fly", str(good_plan), "--ports", "14999",
                        "--corridor", "nan"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "--corridor" in r.stderr and "Traceback" not in r.stderr
    plan_dir = _edited(tmp_path, good_plan, lambda m: _set_alt(m, -500.0))
    r = subprocess.run([str(DRONEPAINT), "fly", plan_dir, "--ports", "14999"],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2, r.stderr
    assert "vehicle 2: item" in r.stderr and "AMSL" in r.stderr and "Traceback" not in r.stderr
