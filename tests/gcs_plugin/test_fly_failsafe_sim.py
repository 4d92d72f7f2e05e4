"""`dronepaint fly` never leaves a vehicle in the air untended, keeps its records through a
`kill -9` and gives the vehicles their own PX4 parameters back (issue 14). Each test runs the
installed `dronepaint fly` as a subprocess against simulated vehicles and judges from the
vehicles' side: the autopilots' state and the sim's own flight-log CSVs."""

from __future__ import annotations

import asyncio
import csv
import dataclasses
import json
import os
import signal
import subprocess

import pytest

from gcs_plugin.cli.main import main
from tests.conftest import REPO
from tests.gcs_plugin.sim_helpers import FleetThread, async_test, sim_links, waypoint_items

pytestmark = pytest.mark.timeout(240)

ORIGIN = "47.397742,8.545594,488"
DRAWING = REPO / "mission" / "examples" / "square_circle.json"
DRONEPAINT = str(REPO / ".venv" / "bin" / "dronepaint")
SPEEDUP = 5.0
TUNED = ("MPC_XY_P", "MPC_ACC_HOR", "MPC_JERK_AUTO", "NAV_MC_ALT_RAD", "MPC_XY_CRUISE",
         "MPC_Z_V_AUTO_UP", "MPC_Z_V_AUTO_DN")


def _plan(tmp_path, n: int, end: str, *extra: str) -> tuple:
    out = tmp_path / "plan"
    assert main(["plan", str(DRAWING), "--origin", ORIGIN, "--out", str(out), "--vehicles",
                 str(n), "--end", end, *extra]) == 0
    home = json.loads((out / "vehicle_1.plan").read_text())["mission"]["plannedHomePosition"]
    return out, tuple(home)


def _fly(plan_dir, ft: FleetThread, log, *extra) -> subprocess.Popen:
    return subprocess.Popen([DRONEPAINT, "fly", str(plan_dir), "--connect", ",".join(ft.urls()),
                             "--log", str(log), *extra],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _wait(ft: FleetThread, predicate, timeout_s: float) -> bool:
    """Wait (on the fleet's own loop) until predicate() holds; False on timeout."""
    fut = asyncio.run_coroutine_threadsafe(ft.fleet.run_until(predicate, timeout_s), ft._loop)
    return fut.result(timeout_s + 10.0)


def _aps(ft: FleetThread):
    return [v.autopilot for v in ft.fleet.vehicles]


def _mid_show(ap) -> bool:
    return ap.armed and ap.in_air and ap.mode.name == "AUTO_MISSION" and \
        ap.mission_current_seq >= 6


def _on_ground(ap) -> bool:
    return not ap.armed and ap.alt_rel_home_m < 0.3


def _last_log_row(simlog, vid: int) -> dict:
    rows = list(csv.DictReader((simlog / f"vehicle_{vid}.csv").open()))
    assert rows, f"sim flight log of vehicle {vid} is empty"
    return rows[-1]


def _rows_on_disk(path) -> int:
    """Complete data rows of a CSV as the disk has it now (0 before the file exists)."""
    try:
        text = path.read_text()
    except FileNotFoundError:
        return 0
    return max(text.count("\n") - 1, 0)


def _inject(ft: FleetThread, index: int, **faults) -> None:
    v = ft.fleet.vehicles[index]
    ft._loop.call_soon_threadsafe(v.set_faults, dataclasses.replace(v.faults, **faults))


def test_dropout_with_land_at_end_lands_every_other_vehicle(tmp_path):
    """Vehicle 2 stops answering mid-show (the `2:silent=T` fault); the policy holds vehicle 1
    and --land-at-end lands it although it never finished (plan --end hold: nothing else would
    bring it down). Judged from the sim: disarmed, on the ground, in its own flight log."""
    plan_dir, home = _plan(tmp_path, 2, "hold")
    log, simlog = tmp_path / "log", tmp_path / "simlog"
    with FleetThread(2, origin=home, spacing_m=8.0, speedup=SPEEDUP, log_dir=simlog) as ft:
        ap1, ap2 = _aps(ft)
        proc = _fly(plan_dir, ft, log, "--land-at-end", "--abort-hold", "1")
        assert _wait(ft, lambda: _mid_show(ap1) and _mid_show(ap2), 90.0), proc.stderr
        _inject(ft, 1, silent_at_s=0.0)
        _out, err = proc.communicate(timeout=150)
        v1_seq, v1_total = ap1.mission_current_seq, len(ap1.get_items(0))
        assert _wait(ft, lambda: _on_ground(ap1), 5.0), (ap1.mode, ap1.alt_rel_home_m)
    assert proc.returncode == 1, err
    assert v1_seq < v1_total - 1  # held mid-stroke, never finished: landed by fly
    row = _last_log_row(simlog, 1)
    assert row["armed"] == "0" and abs(float(row["alt_rel_home_m"])) < 0.3, row
    s = json.loads((log / "fly_summary.json").read_text())
    assert s["complete"] is True and s["aborted"] is None
    v1, v2 = sorted(s["vehicles"], key=lambda v: v["id"])
    assert v1["end"]["steps"] == ["land"] and v1["end"]["result"] == "landed", v1["end"]
    assert any("dropped out" in e for e in v1["events"]), v1["events"]
    assert v2["state"] == "dropped" and v2["end"]["result"] == "unreachable", v2


def test_sigterm_mid_show_lands_the_vehicles(tmp_path):
    plan_dir, home = _plan(tmp_path, 2, "hold")
    log, simlog = tmp_path / "log", tmp_path / "simlog"
    with FleetThread(2, origin=home, spacing_m=8.0, speedup=SPEEDUP, log_dir=simlog) as ft:
        aps = _aps(ft)
        proc = _fly(plan_dir, ft, log, "--abort-hold", "1")
        assert _wait(ft, lambda: all(_mid_show(ap) for ap in aps), 90.0)
        proc.send_signal(signal.SIGTERM)
        _out, err = proc.communicate(timeout=120)
        assert _wait(ft, lambda: all(_on_ground(ap) for ap in aps), 5.0), \
            [(ap.mode, ap.alt_rel_home_m) for ap in aps]
    assert proc.returncode == 1 and "SIGTERM" in err, err
    assert "Traceback" not in err, err
    for vid in (1, 2):
        row = _last_log_row(simlog, vid)
        assert row["armed"] == "0" and abs(float(row["alt_rel_home_m"])) < 0.3, row
    s = json.loads((log / "fly_summary.json").read_text())
    assert s["complete"] is True and "interrupted" in s["aborted"], s["aborted"]
    for v in s["vehicles"]:
        assert v["end"]["steps"] == ["hold", "land"] and v["end"]["result"] == "landed", v
        assert v["params"]["restored"] is True, v["params"]


def _read_params(url: str, names) -> dict:
    """Ask the simulated vehicle for its parameters over MAVLink (PARAM_REQUEST_READ)."""
    from gcs_plugin.links.px4 import PX4Link

    async def go() -> dict:
        link = PX4Link(url, system_id=1)
        try:
            await link.connect(15.0)
            return {n: await link.get_param(n) for n in names}
        finally:
            await link.close()

    return asyncio.run(go())


def test_kill_9_leaves_records_and_the_next_fly_restores_the_vehicles_own_params(tmp_path):
    # The plan ends with RTL and the vehicle returns at its altitude (its RTL_RETURN_ALT set
    # low by its operator): after the kill it lands on its home, where the next fly expects it.
    plan_dir, home = _plan(tmp_path, 1, "rtl", "--speed", "0.5")
    log1, log2, log3 = tmp_path / "log1", tmp_path / "log2", tmp_path / "log3"
    with FleetThread(1, origin=home, speedup=SPEEDUP) as ft:
        (ap,) = _aps(ft)
        ft._loop.call_soon_threadsafe(ap.params.set, "RTL_RETURN_ALT", 5.0)
        own = {n: ap.params.get(n) for n in TUNED}
        assert _wait(ft, lambda: ap.params.get("RTL_RETURN_ALT") == 5.0, 5.0)
        proc = _fly(plan_dir, ft, log1)
        assert _wait(ft, lambda: _mid_show(ap) and ap.params.get("MPC_XY_P") != own["MPC_XY_P"],
                     90.0)
        # rows reach the disk as they are recorded (not at the end): wait for the file to grow
        # while fly runs, and kill it right then
        record = log1 / "flight_1.csv"
        rows_seen = _rows_on_disk(record)
        assert _wait(ft, lambda: _rows_on_disk(record) > rows_seen, 10.0)
        rows_seen = _rows_on_disk(record)
        os.kill(proc.pid, signal.SIGKILL)
        proc.communicate(timeout=30)
        tuned_left = {n: ap.params.get(n) for n in TUNED}
        seq_at_kill = ap.mission_current_seq

        # the records up to the kill: a valid CSV, every row complete, none that was on the
        # disk a moment before the kill lost, the last one mid-show
        rows = list(csv.DictReader(record.open()))
        assert len(rows) >= rows_seen > 50
        assert all(None not in r.values() and r["t_unix_s"] for r in rows)
        assert rows[-1]["flight_mode"] == "AUTO.MISSION"
        assert any(r["flight_mode"] == "AUTO.MISSION" for r in rows)
        partial = json.loads((log1 / "fly_summary.json").read_text())
        assert partial["complete"] is False
        saved = json.loads((plan_dir / "params_saved_sys1.json").read_text())
        assert saved["saved"]["MPC_XY_P"] == pytest.approx(own["MPC_XY_P"])
        assert tuned_left["MPC_XY_P"] == pytest.approx(saved["tuned"]["MPC_XY_P"])

        # still flying its mission: a new fly refuses (exit 2) and does not restart it
        r = subprocess.run([DRONEPAINT, "fly", str(plan_dir), "--connect", ft.urls()[0],
                            "--log", str(log2)], capture_output=True, text=True, timeout=120)
        assert r.returncode == 2, r.stderr
        # (the home-position check may refuse it first: it is not standing on its home)
        assert ("vehicle 1" in r.stderr and "already in the air" in r.stderr) or \
            ("px4:1" in r.stderr and "not where the plan expects" in r.stderr), r.stderr
        assert ap.mission_current_seq >= seq_at_kill and ap.params.get("MPC_XY_P") == \
            pytest.approx(tuned_left["MPC_XY_P"])

        # it lands by itself (the plan ends with RTL); the next fly restores, flies, restores
        assert _wait(ft, lambda: _on_ground(ap), 120.0)
        r = subprocess.run([DRONEPAINT, "fly", str(plan_dir), "--connect", ft.urls()[0],
                            "--log", str(log3), "--land-at-end"],
                           capture_output=True, text=True, timeout=180)
        assert r.returncode == 0, r.stderr
        read_back = _read_params(ft.urls()[0], TUNED)
    assert read_back == pytest.approx(own), (read_back, own, tuned_left)
    s = json.loads((log3 / "fly_summary.json").read_text())
    (v,) = s["vehicles"]
    assert v["params"]["restored_from_interrupted_run"]["MPC_XY_P"] == pytest.approx(
        own["MPC_XY_P"])
    assert v["params"]["own"] == pytest.approx(own)
    assert not (plan_dir / "params_saved_sys1.json").exists()


@async_test
async def test_a_vehicle_already_in_the_air_is_refused_before_anything_is_sent():
    from gcs_plugin.swarm.flight import FlyOptions, VehicleAirborne, VehiclePlan, fly_swarm
    from mission.model import GeoPoint

    async with sim_links(1, speedup=SPEEDUP) as (fleet, (link,)):
        ap = fleet.vehicles[0].autopilot
        home = GeoPoint(*ap.home)
        items = waypoint_items(home, [(0, 0, 5), (3, 0, 5)])
        await link.arm()
        await link.takeoff(3.0)
        assert await fleet.run_until(lambda: ap.in_air and ap.alt_rel_home_m > 2.0, 30.0)
        assert await fleet.run_until(lambda: link.status_hub.latest is not None
                                     and link.status_hub.latest.in_air, 10.0)
        before = ap.get_items(0)
        with pytest.raises(VehicleAirborne, match=r"vehicle 1 \(px4:1\) is already in the air"):
            await fly_swarm([(VehiclePlan(1, tuple(items), home, 2.0), link)],
                            FlyOptions(endurance_s=None))
        assert ap.get_items(0) == before and ap.in_air  # nothing uploaded, left flying
        assert ap.params.get("MPC_XY_P") == pytest.approx(0.95)  # nothing tuned


@pytest.mark.slow
def test_low_battery_mid_show_returns_that_vehicle_and_holds_the_other(tmp_path):
    plan_dir, home = _plan(tmp_path, 2, "hold")
    log = tmp_path / "log"
    with FleetThread(2, origin=home, spacing_m=8.0, speedup=SPEEDUP) as ft:
        aps = _aps(ft)
        proc = _fly(plan_dir, ft, log, "--abort-hold", "1")
        assert _wait(ft, lambda: all(_mid_show(ap) for ap in aps), 90.0)
        _inject(ft, 0, battery_frac=0.10, battery_at_s=0.0)
        assert _wait(ft, lambda: aps[0].mode.name == "AUTO_RTL", 30.0), aps[0].mode
        _out, err = proc.communicate(timeout=180)
        assert _wait(ft, lambda: all(_on_ground(ap) for ap in aps), 5.0)
    assert proc.returncode == 1, err
    s = json.loads((log / "fly_summary.json").read_text())
    v1, v2 = sorted(s["vehicles"], key=lambda v: v["id"])
    assert v1["state"] == "low_battery" and v1["battery_last_frac"] == pytest.approx(0.1, abs=0.02)
    assert any("battery 10% below the reserve 25%" in e for e in v1["events"]), v1["events"]
    assert any("hold_all: px4:1 low battery" in e for e in v2["events"]), v2["events"]
    assert v2["end"]["steps"] == ["hold", "land"] and v2["end"]["result"] == "landed"
    assert v1["upload_retries"] == 0 and v1["link"]["position_samples"] > 50
