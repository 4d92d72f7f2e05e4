"""`dronepaint run … --crazyflie`: a recorded operator paints with two simulated Crazyflies
(real cflib over CRTP/UDP against `dronepaint sim --crazyflies 2`)."""

from __future__ import annotations

import re
import subprocess
import sys

import pytest

from gcs_plugin.cli.main import main
from gcs_plugin.demo.virtual_operator import points_along, shape_path_px
from gcs_plugin.operator.journal import read_journal, replay
from gcs_plugin.operator.session import SessionState
from sim_harness.ports import consecutive_free_udp_ports
from tests.gcs_plugin.test_demo_run import FPS, Script

pytestmark = pytest.mark.timeout(120)


def _show(path) -> None:
    sc = Script(path, seed=4)
    sc.show("five", 0.5)
    sc.show("thumbs up", 1.6)
    sc.show("five", 0.5)
    path = points_along(shape_path_px("square", (320.0, 220.0), 160.0), 170.0, FPS)
    sc.show("five", 0.3, [path[0]] * 9)
    sc.show("one", 0.5, [path[0]] * 15)
    sc.show("one", 0.0, path)
    sc.show("five", 0.5)
    sc.show("okay", 1.6)
    sc.show("five", 0.5)
    sc.close()


def test_run_paints_with_two_simulated_crazyflies(tmp_path, capsys):
    rec = tmp_path / "show.jsonl"
    _show(rec)
    base = consecutive_free_udp_ports(3) + 1
    sim = subprocess.Popen(
        [sys.executable, "-m", "gcs_plugin.cli.main", "sim", "--crazyflies", "2",
         "--base-port", str(base), "--duration", "90"], stderr=subprocess.PIPE, text=True)
    try:
        assert "2 Crazyflie(s)" in sim.stderr.readline()
        journal = tmp_path / "j.jsonl"
        uris = f"udp://127.0.0.1:{base},udp://127.0.0.1:{base + 1}"
        rc = main(["run", "--recording", str(rec), "--crazyflie", uris, "--fast",
                   "--speed", "0.5", "--console-port", "0", "--journal", str(journal)])
    finally:
        sim.terminate()
        sim.wait(10)
    events = read_journal(journal).events
    assert rc == 0, [e for e in events if e["type"] in ("feedback", "refusal")]
    session = replay(events)
    assert session.state is SessionState.LANDED and len(session.flown) == 1
    fb = [e for e in events if e["type"] == "feedback"]
    results = [e["result"] for e in fb if e["what"] == "vehicle_result"]
    assert len(results) == 2 and all(r["ok"] for r in results), results
    ready = [e for e in fb if e["what"] == "plan_ready"]
    assert ready and ready[0]["summary"]["indoor"]["min_separation_m"] >= 0.3
    # both drones flew the painting: their tracks follow the trajectories (telemetry)
    devs = re.findall(r"deviation from the trajectory mean ([\d.]+) m max ([\d.]+) m",
                      capsys.readouterr().err)
    assert len(devs) == 2, devs
    assert all(float(mean) < 0.05 and float(mx) < 0.15 for mean, mx in devs), devs
