"""Plan writes each vehicle's verified trajectory; fly re-checks the separation on them."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pymap3d
import pytest

from gcs_plugin.cli.main import main
from gcs_plugin.plan_io.trajectory_files import (
    read_trajectory_csv,
    recheck_separation,
    trajectory_path,
    write_trajectory_csv,
)
from mission.errors import SeparationError
from mission.files import read_plan
from mission.model import Trajectory
from mission.timing import time_path
from sim_harness.ports import free_udp_ports
from tests.conftest import REPO
from tests.gcs_plugin.sim_helpers import FleetThread

pytestmark = pytest.mark.timeout(120)

EXAMPLE = REPO / "mission" / "examples" / "square_circle.json"
ORIGIN = (47.397742, 8.545594, 488.0)


def _plan(out, *extra) -> None:
    assert main(["plan", str(EXAMPLE), "--origin", ",".join(map(str, ORIGIN)), "--out",
                 str(out), *extra]) == 0


def _line(x_m: float, z_m: float = 1.0) -> Trajectory:
    """A 1 m line along north at x_m, rest to rest at 0.5 m/s (flyable indoors too)."""
    pos = np.column_stack([np.full(41, x_m), np.linspace(-0.5, 0.5, 41), np.full(41, z_m)])
    return Trajectory(t_s=time_path(pos, 0.5, 2.0), pos_enu_m=pos,
                      light_on=np.ones(41, dtype=bool))


def test_plan_writes_verified_trajectories_in_the_origin_frame(tmp_path):
    out = tmp_path / "plan"
    _plan(out, "--vehicles", "2", "--speed", "2")
    summary = json.loads((out / "summary.json").read_text())
    for vid in (1, 2):
        tr = read_trajectory_csv(trajectory_path(out, vid))
        assert tr.light_on.any() and not tr.light_on.all()
        # every waypoint of the .plan lies on the trajectory (ENU from --origin, no offset)
        wps = [it for it in read_plan(out / f"vehicle_{vid}.plan").items if it.command == 16]
        e, n, u = pymap3d.geodetic2enu(np.array([w.x for w in wps]) / 1e7,
                                       np.array([w.y for w in wps]) / 1e7,
                                       np.array([w.z for w in wps]), *ORIGIN)
        pts = np.column_stack([e, n, u])
        d = np.linalg.norm(pts[:, None, :] - tr.pos_enu_m[None, :, :], axis=2).min(axis=1)
        assert d.max() < 0.1, (vid, d.max())
    rep = recheck_separation(out, [1, 2])
    assert rep["vehicles"] == [1, 2] and rep["missing"] == []
    assert rep["limit_m"] == summary["min_separation_limit_m"]
    assert rep["min_separation_m"] == pytest.approx(summary["min_separation_m"], abs=0.05)


def test_recheck_refuses_a_missing_file_and_names_the_pair(tmp_path):
    from gcs_plugin.errors import WorldMismatch

    write_trajectory_csv(trajectory_path(tmp_path, 1), _line(0.0))
    assert recheck_separation(tmp_path, [1]) is None       # one vehicle: nobody to meet
    with pytest.raises(WorldMismatch, match=r"vehicles \[2\]"):
        recheck_separation(tmp_path, [1, 2])    # never a silent pass on a missing file
    write_trajectory_csv(trajectory_path(tmp_path, 2), _line(1.0))
    write_trajectory_csv(trajectory_path(tmp_path, 3), _line(3.0))
    with pytest.raises(SeparationError, match=r"1.*2|2.*1"):
        recheck_separation(tmp_path, [1, 2, 3])  # 1.0 m < the outdoor 1.5 m
    with pytest.raises(WorldMismatch, match=r"vehicles \[4\]"):
        recheck_separation(tmp_path, [1, 3, 4])
    rep = recheck_separation(tmp_path, [1, 3])
    assert rep["vehicles"] == [1, 3] and rep["missing"] == [] and rep["limit_m"] == 1.5
    assert rep["min_separation_m"] == pytest.approx(3.0, abs=0.05)  # a conservative bound
    (tmp_path / "summary.json").write_text(json.dumps({"min_separation_limit_m": 0.8}))
    assert recheck_separation(tmp_path, [1, 2, 3])["limit_m"] == 0.8


def test_fly_refuses_a_swarm_whose_trajectories_conflict_before_uploading(tmp_path, capsys):
    out = tmp_path / "plan"
    _plan(out, "--vehicles", "2", "--speed", "2")
    home = tuple(json.loads((out / "vehicle_1.plan").read_text())
                 ["mission"]["plannedHomePosition"])
    # vehicle 2's file now says it flies exactly where vehicle 1 does
    shutil.copy(trajectory_path(out, 1), trajectory_path(out, 2))
    with FleetThread(2, origin=home, spacing_m=8.0, speedup=5.0) as ft:
        code = main(["fly", str(out), "--connect", ",".join(ft.urls()), "--log",
                     str(tmp_path / "log")])
        uploads = [v.endpoint.missions.uploads_completed for v in ft.fleet.vehicles]
        tuned = [v.autopilot.params.get("MPC_XY_P") for v in ft.fleet.vehicles]
    err = capsys.readouterr().err
    assert code == 2, err
    assert "separation" in err.lower()
    assert uploads == [0, 0]
    assert tuned == [pytest.approx(0.95)] * 2  # no PX4 parameter was set either
    assert not (tmp_path / "log" / "fly_summary.json").exists()


def test_crazyflie_fly_rechecks_with_the_plans_own_limit(tmp_path, capsys):
    write_trajectory_csv(trajectory_path(tmp_path, 1), _line(-0.5))
    write_trajectory_csv(trajectory_path(tmp_path, 2), _line(0.5))  # 1.0 m apart
    (tmp_path / "summary.json").write_text(json.dumps({"min_separation_limit_m": 1.2}))
    p1, p2 = free_udp_ports(2)  # nothing listens: the check comes before connecting
    code = main(["fly", str(tmp_path), "--crazyflie",
                 f"udp://127.0.0.1:{p1},udp://127.0.0.1:{p2}"])
    assert code == 2
    assert "separation" in capsys.readouterr().err.lower()
