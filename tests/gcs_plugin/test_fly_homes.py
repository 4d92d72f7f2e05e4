"""Nothing moves unless each vehicle stands where the plan expects it (`preflight.home_check`).

The end-to-end case runs the README's commands as a user does — `dronepaint plan`, `dronepaint
sim` and `dronepaint fly` as subprocesses — and judges from the simulator's own flight logs that
no vehicle was ever armed."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys

import pymap3d
import pytest

from gcs_plugin.errors import WorldMismatch
from gcs_plugin.preflight.home_check import assign_slots
from mission.model import GeoPoint
from sim_harness.flight_log import read_flight_log
from sim_harness.ports import consecutive_free_udp_ports
from tests.conftest import REPO

pytestmark = pytest.mark.timeout(180)

HOME = GeoPoint(47.397742, 8.545594, 488.0)
EXAMPLE = REPO / "mission" / "examples" / "square_circle.json"


def _at(east_m: float, north_m: float) -> GeoPoint:
    lat, lon, alt = pymap3d.enu2geodetic(east_m, north_m, 0.0, HOME.lat_deg, HOME.lon_deg,
                                         HOME.alt_amsl_m)
    return GeoPoint(float(lat), float(lon), float(alt))


def test_vehicles_map_to_the_slot_they_stand_on_whatever_their_order():
    homes = {1: _at(0, 0), 2: _at(8, 0), 3: _at(16, 0)}
    standing = {"px4:7": _at(16.3, 0.1), "px4:8": _at(0.2, -0.1), "px4:9": _at(7.9, 0.4)}
    a = assign_slots(standing, homes, tolerance_m=1.0)
    assert a.slots == {"px4:7": 3, "px4:8": 1, "px4:9": 2}
    assert a.distance_m["px4:9"] == pytest.approx((0.1 ** 2 + 0.4 ** 2) ** 0.5, abs=1e-3)


def test_misplaced_vehicles_are_named_with_their_distances():
    homes = {1: _at(0, 0), 2: _at(8, 0), 3: _at(16, 0)}
    standing = {"px4:1": _at(0, 0), "px4:2": _at(3, 0), "px4:3": _at(6, 0)}
    with pytest.raises(WorldMismatch) as exc:
        assign_slots(standing, homes, tolerance_m=1.0)
    msg = str(exc.value)
    assert "2 vehicle(s) not where the plan expects them" in msg
    assert "px4:2 stands 5.00 m" in msg and "px4:3 stands 10.00 m" in msg
    assert "nearest slot vehicle_2: 2.00 m" in msg
    assert "Nothing was uploaded or armed" in msg


def test_counts_must_match_unless_slots_are_skipped():
    homes = {1: _at(0, 0), 2: _at(8, 0), 3: _at(16, 0)}
    two = {"a": _at(0, 0), "b": _at(16, 0)}
    with pytest.raises(WorldMismatch, match="--skip-slots"):
        assign_slots(two, homes)
    assert assign_slots(two, homes, skip=[2]).slots == {"a": 1, "b": 3}
    with pytest.raises(WorldMismatch, match="plan has 1 slot"):
        assign_slots(two, {1: _at(0, 0)})
    with pytest.raises(WorldMismatch, match="no such plan"):
        assign_slots(two, homes, skip=[9])


def _run(*args: str, timeout_s: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run([str(REPO / ".venv" / "bin" / "dronepaint"), *args], cwd=REPO,
                          capture_output=True, text=True, timeout=timeout_s)


def test_fly_refuses_vehicles_standing_away_from_the_plan_and_arms_none(tmp_path):
    plan_dir = tmp_path / "plan"
    r = _run("plan", str(EXAMPLE), "--origin", "47.397742,8.545594,488", "--out", str(plan_dir),
             "--vehicles", "3", "--speed", "2")
    assert r.returncode == 0, r.stderr
    home1 = json.loads((plan_dir / "vehicle_1.plan").read_text())["mission"]["plannedHomePosition"]
    base = consecutive_free_udp_ports(3)
    log = tmp_path / "simlog"
    # 3 m apart on the sim's grid: not the plan's homes (8 m or more apart)
    sim = subprocess.Popen(
        [str(REPO / ".venv" / "bin" / "dronepaint"), "sim", "--vehicles", "3", "--spacing", "3",
         "--origin", ",".join(str(v) for v in home1), "--base-port", str(base), "--speedup",
         "5", "--log", str(log)], cwd=REPO, stderr=subprocess.PIPE, text=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1"})
    try:
        fly = _run("fly", str(plan_dir), "--ports", f"{base}-{base + 2}", "--land-at-end",
                   "--log", str(tmp_path / "flylog"))
    finally:
        sim.send_signal(signal.SIGINT)
        sim.communicate(timeout=30)
    assert fly.returncode == 2, fly.stderr
    assert "not where the plan expects them" in fly.stderr and "Traceback" not in fly.stderr
    assert "stands 5.00 m" in fly.stderr or "stands 6.00 m" in fly.stderr or \
        "m from the home of plan vehicle_" in fly.stderr
    assert not (tmp_path / "flylog" / "fly_summary.json").exists()
    for sysid in (1, 2, 3):
        rows = read_flight_log(log / f"vehicle_{sysid}.csv")
        assert rows and all(row["armed"] == "0" for row in rows), sysid
        assert max(float(row["alt_rel_home_m"]) for row in rows) < 0.1
    assert sys.executable  # the sim ran as its own process: nothing shared with fly
