"""Issue 13's swarm case as a user runs it: 8 vehicles sharing one circle (1.5 m minimum),
`dronepaint plan` → `dronepaint sim --plan` → `dronepaint fly`, every command a subprocess,
judged from the simulator's own flight logs (`tests.sim_log_checks`, independent of fly).

- offboard: the plan's verified trajectories are streamed on their own time law and checked
  again before arming; the closest two vehicles came over the whole airborne flight (sim logs)
  must be >= 1.5 m, and each vehicle's light must cover its share of the circle;
- mission: PX4 times the missions itself; shares that meet end to end within the timing
  tolerance cannot be proven apart on PX4's timing, so fly refuses (exit 2) and arms nothing.
"""

from __future__ import annotations

import json
import math
import subprocess
from pathlib import Path

import pytest

from sim_harness.ports import consecutive_free_udp_ports
from tests.conftest import REPO
from tests.sim_log_checks import (
    light_coverage,
    lit_stroke_points,
    min_separation_airborne,
    read_rows,
)

DRONEPAINT = str(REPO / ".venv" / "bin" / "dronepaint")
ORIGIN = (47.397742, 8.545594, 488.0)
N = 8


def _circle(path: Path) -> Path:
    a = [2 * math.pi * k / 120 for k in range(121)]
    pts = [[320 + 150 * math.cos(x), 240 + 150 * math.sin(x)] for x in a]
    path.write_text(json.dumps({"image_size_px": [640, 480], "strokes": [
        {"points_px": pts, "t_s": [k / 30 for k in range(121)]}]}))
    return path


@pytest.fixture(scope="module")
def circle_plan(tmp_path_factory) -> Path:
    tmp = tmp_path_factory.mktemp("circle")
    out = tmp / "plan"
    r = subprocess.run([DRONEPAINT, "plan", str(_circle(tmp / "circle.json")), "--origin",
                        ",".join(map(str, ORIGIN)), "--out", str(out), "--vehicles", str(N),
                        "--share", "split", "--canvas-width", "12"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert json.loads((out / "summary.json").read_text())["min_separation_limit_m"] == 1.5
    return out


def _fly(plan: Path, tmp: Path, mode: str, speedup: str) -> tuple:
    base = consecutive_free_udp_ports(N)
    log = tmp / f"simlog_{mode}"
    sim = subprocess.Popen([DRONEPAINT, "sim", "--plan", str(plan), "--base-port", str(base),
                            "--speedup", speedup, "--log", str(log)],
                           stderr=subprocess.PIPE, text=True)
    try:
        assert "vehicle(s)" in sim.stderr.readline()
        fly = subprocess.run([DRONEPAINT, "fly", str(plan), "--ports", f"{base}-{base + N - 1}",
                              "--mode", mode, "--land-at-end", "--log", str(tmp / f"fly_{mode}")],
                             capture_output=True, text=True, timeout=300)
    finally:
        sim.terminate()
        sim.wait(timeout=30)
    logs = {i: read_rows(log / f"vehicle_{i}.csv") for i in range(1, N + 1)}
    return fly, logs


@pytest.mark.timeout(400)
def test_offboard_swarm_keeps_its_separation_and_paints_its_shares(circle_plan, tmp_path):
    fly, logs = _fly(circle_plan, tmp_path, "offboard", "1")
    assert fly.returncode == 0, fly.stderr[-3000:]
    sep = min_separation_airborne(logs, ORIGIN)
    print(f"offboard: closest pair {sep}")
    assert sep["pair"] is not None and sep["min_m"] >= 1.5, sep
    for vid, rows in logs.items():
        cov = light_coverage(rows, lit_stroke_points(circle_plan / f"vehicle_{vid}.trajectory.csv"),
                             ORIGIN)
        assert cov["coverage"] >= 0.95 and cov["stray_share"] <= 0.02, (vid, cov)
    summary = json.loads((tmp_path / "fly_offboard" / "fly_summary.json").read_text())
    assert summary["guards"]["separation"]["tripped"] is None
    assert summary["guards"]["separation"]["closest_m"] >= 1.5


@pytest.mark.timeout(200)
def test_mission_mode_refuses_shares_it_cannot_prove_apart_on_px4_timing(circle_plan, tmp_path):
    fly, logs = _fly(circle_plan, tmp_path, "mission", "5")
    assert fly.returncode == 2, fly.stderr[-3000:]
    assert "Mission mode cannot guarantee this plan on PX4's own timing" in fly.stderr
    assert "Traceback" not in fly.stderr
    for vid, rows in logs.items():
        assert rows and all(r["armed"] == "0" for r in rows), vid
