"""Offboard: a ground station that dies mid-stroke leaves each vehicle holding where it is.

PX4's offboard-loss action by default (COM_OBL_RC_ACT 0, position mode) needs RC; without RC
real PX4 SITL returns home, straight across the formation (measured, tests/px4). `dronepaint fly`
sets COM_OBL_RC_ACT = 5 (hold) before arming and restores the vehicle's own value afterwards.
Judged from the simulated vehicle itself: its parameter while streaming, its mode after
`kill -9` of fly, and the parameter after a normal flight.
"""

from __future__ import annotations

import asyncio
import json
import signal
import subprocess

import pytest

from gcs_plugin.cli.main import main
from tests.conftest import REPO
from tests.gcs_plugin.sim_helpers import FleetThread

pytestmark = pytest.mark.timeout(200)

DRONEPAINT = str(REPO / ".venv" / "bin" / "dronepaint")
ORIGIN = "47.397742,8.545594,488"


def _plan(tmp_path):
    drawing = tmp_path / "line.json"
    drawing.write_text(json.dumps({"image_size_px": [640, 480], "strokes": [
        {"t_s": [0, 1, 2], "points_px": [[120, 300], [320, 300], [520, 300]]}]}))
    out = tmp_path / "plan"
    assert main(["plan", str(drawing), "--origin", ORIGIN, "--out", str(out),
                 "--canvas-width", "8", "--base-alt", "3", "--depth-span", "0"]) == 0
    home = json.loads((out / "vehicle_1.plan").read_text())["mission"]["plannedHomePosition"]
    return out, tuple(home)


def _wait(ft: FleetThread, predicate, timeout_s: float) -> bool:
    fut = asyncio.run_coroutine_threadsafe(ft.fleet.run_until(predicate, timeout_s), ft._loop)
    return fut.result(timeout_s + 10.0)


def test_fly_killed_mid_stream_leaves_the_vehicle_holding_not_returning(tmp_path):
    plan_dir, home = _plan(tmp_path)
    with FleetThread(1, origin=home, speedup=1.0) as ft:
        ap = ft.fleet.vehicles[0].autopilot
        assert ap.params.get("COM_OBL_RC_ACT") == 0          # PX4's default
        fly = subprocess.Popen([DRONEPAINT, "fly", str(plan_dir), "--connect", ft.urls()[0],
                                "--mode", "offboard", "--log", str(tmp_path / "log")],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        try:
            assert _wait(ft, lambda: ap.mode.name == "OFFBOARD" and ap.alt_rel_home_m > 2.0,
                         90.0), "never streaming"
            assert ap.params.get("COM_OBL_RC_ACT") == 5      # hold, set by fly before arming
            fly.send_signal(signal.SIGKILL)
            fly.wait(timeout=10)
            assert _wait(ft, lambda: ap.mode.name != "OFFBOARD", 10.0)
            assert ap.mode.name == "AUTO_LOITER", ap.mode    # holding, not AUTO_RTL
            assert ap.armed and ap.alt_rel_home_m > 2.0
        finally:
            if fly.poll() is None:
                fly.kill()


def test_a_normal_offboard_flight_restores_the_loss_action(tmp_path):
    plan_dir, home = _plan(tmp_path)
    with FleetThread(1, origin=home, speedup=1.0) as ft:
        ap = ft.fleet.vehicles[0].autopilot
        code = main(["fly", str(plan_dir), "--connect", ft.urls()[0], "--mode", "offboard",
                     "--land-at-end", "--log", str(tmp_path / "log")])
        assert code == 0
        assert ap.params.get("COM_OBL_RC_ACT") == 0
