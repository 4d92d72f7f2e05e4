"""`dronepaint plan` at drone-show scale (issue 17), run as a user does (subprocess) and judged
from the files a vehicle would fly: every trajectory file re-verified by `check_separation`."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from gcs_plugin.plan_io.show_files import ROUNDING_BOUND_M, write_show_files
from gcs_plugin.plan_io.trajectory_files import read_trajectory_csv, trajectory_path
from mission.config import PlanConfig
from mission.files import plan_to_text, read_drawing, read_plan, wpl_to_text
from mission.formation import formation_offsets
from mission.model import GeoPoint
from mission.separation import check_separation
from mission.show_pipeline import plan_show_drawing
from mission.swarm import SwarmConfig

REPO = Path(__file__).resolve().parents[2]
DRONEPAINT = str(Path(sys.executable).parent / "dronepaint")
EXAMPLE = str(REPO / "mission" / "examples" / "square_circle.json")
ORIGIN = "47.397742,8.545594,488.0"
GRID = ["--formation", "grid", "--formation-plane", "horizontal", "--share", "copy"]


def _plan(out: Path, n: int, *extra: str) -> subprocess.CompletedProcess:
    return subprocess.run([DRONEPAINT, "plan", EXAMPLE, "--origin", ORIGIN, "--vehicles", str(n),
                           *GRID, *extra, "--out", str(out)], capture_output=True, text=True,
                          timeout=900)


def test_300_copies_plan_and_every_trajectory_file_is_verified_apart(tmp_path):
    out = tmp_path / "show"
    r = _plan(out, 300, "--formation-spacing", "4")
    assert r.returncode == 0, r.stderr
    assert "assignment" in r.stderr and "writing" in r.stderr  # progress bars on stderr
    s = json.loads((out / "summary.json").read_text())
    assert len(s["vehicles"]) == 300 and s["families"] == 1
    assert s["verification"] == "translation" and s["takeoff"]["mode"] == "simultaneous"
    assert s["min_separation_m"] >= 1.5
    for v in (1, 150, 300):
        assert read_plan(out / f"vehicle_{v}.plan").items
    trajs = [read_trajectory_csv(trajectory_path(out, v)) for v in range(1, 301)]
    rep = check_separation(trajs, 1.5)  # independent, on the files as written
    assert rep.min_separation_m >= 1.5
    assert rep.min_separation_m <= s["min_separation_m"] + 2 * rep.resample_error_m + 1e-6
    # the files are the copies: every one is the first moved by its own constant vector
    for tr in trajs[1:]:
        d = tr.pos_enu_m - trajs[0].pos_enu_m
        assert np.abs(d - d[0]).max() <= 2e-6
        np.testing.assert_array_equal(tr.t_s, trajs[0].t_s)


def test_a_16000_vehicle_plan_over_the_battery_fails_on_the_cheap_check(tmp_path):
    out = tmp_path / "show"
    r = _plan(out, 16000, "--endurance-s", "40")
    assert r.returncode == 2
    assert "battery margin too small" in r.stderr and "needs at least" in r.stderr
    assert not out.exists()


def test_files_are_the_bytes_of_the_reference_writers(tmp_path):
    cfg = PlanConfig(origin=GeoPoint(47.397742, 8.545594, 488.0))
    sw = SwarmConfig(formation="grid", spacing_m=8.0, formation_plane="horizontal")
    result, plan = plan_show_drawing(read_drawing(EXAMPLE), cfg, 12, sw,
                                     homes_enu_m=formation_offsets("grid", 12, 8.0))
    write_show_files(tmp_path, plan, result.missions, ())
    for vm in result.missions:
        v = vm.vehicle_id
        assert (tmp_path / f"vehicle_{v}.plan").read_text() == plan_to_text(
            vm.items, vm.home, vm.cruise_speed_m_s, vm.cruise_speed_m_s, ())
        assert (tmp_path / f"vehicle_{v}.waypoints").read_text() == wpl_to_text(vm.items, vm.home)
        back = read_trajectory_csv(trajectory_path(tmp_path, v))
        np.testing.assert_array_equal(back.t_s, vm.trajectory.t_s)
        np.testing.assert_array_equal(back.light_on, vm.trajectory.light_on)
        np.testing.assert_array_equal(back.color_rgb, np.round(vm.trajectory.color_rgb))
        err = np.linalg.norm(back.pos_enu_m - vm.trajectory.pos_enu_m, axis=1).max()
        assert err <= ROUNDING_BOUND_M


@pytest.mark.slow
def test_16000_copies_on_a_horizontal_grid_plan_and_verify(tmp_path):
    """The issue's target (its wall time and memory are measured in bench/bench_plan.py)."""
    out = tmp_path / "show"
    r = _plan(out, 16000)
    assert r.returncode == 0, r.stderr
    s = json.loads((out / "summary.json").read_text())
    assert len(s["vehicles"]) == 16000 and s["min_separation_m"] >= 1.5
    assert len(list(out.glob("vehicle_*.plan"))) == 16000
    assert len(list(out.glob("vehicle_*.trajectory.csv"))) == 16000


def test_home_layout_needs_the_show_scale_planner(tmp_path, capsys):
    from gcs_plugin.cli.main import main

    out = tmp_path / "small"
    assert main(["plan", EXAMPLE, "--origin", ORIGIN, "--vehicles", "3", "--home-layout",
                 "layered", "--out", str(out)]) == 2
    assert "needs the show-scale planner" in capsys.readouterr().err
    assert not out.exists()
