"""`dronepaint plan` with several vehicles: formations, sharing, verified separation, obstacles."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from gcs_plugin.cli.main import main
from mission.config import PlanConfig
from mission.files import read_drawing, read_plan
from mission.geo import geodetic_to_enu
from mission.model import GeoPoint
from mission.separation import check_separation
from mission.swarm import SwarmConfig
from mission.swarm_pipeline import plan_swarm_drawing

EXAMPLE = str(Path(__file__).resolve().parents[2] / "mission" / "examples" / "square_circle.json")
ORIGIN = "47.397742,8.545594,488.0"
ORIGIN_PT = GeoPoint(47.397742, 8.545594, 488.0)


def _summary(out: Path) -> dict:
    return json.loads((out / "summary.json").read_text())


def test_copy_in_a_line_gives_each_vehicle_its_own_home_and_slot(tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["plan", EXAMPLE, "--origin", ORIGIN, "--vehicles", "4", "--formation", "line",
                 "--formation-spacing", "7", "--out", str(out)]) == 0
    s = _summary(out)
    assert [v["id"] for v in s["vehicles"]] == [1, 2, 3, 4]
    assert s["min_separation_m"] >= 1.5 and s["min_separation_limit_m"] == 1.5
    assert len(s["worst_pair"]) == 2 and len(s["max_deviation_m"]) == 4
    assert all(v["reference_deviation_m"] == d
               for v, d in zip(s["vehicles"], s["max_deviation_m"], strict=True))
    homes = {read_plan(out / f"vehicle_{i}.plan").home for i in range(1, 5)}
    assert len(homes) == 4
    assert "swarm: minimum separation" in capsys.readouterr().out


def test_copies_are_the_drawing_shifted_along_the_canvas():
    cfg = PlanConfig(origin=ORIGIN_PT)  # heading 180: the canvas runs east
    _, plan = plan_swarm_drawing(read_drawing(EXAMPLE), cfg, 3,
                                 SwarmConfig(formation="line", spacing_m=7.0, heading_deg=0.0,
                                             formation_plane="vertical"))
    lit = [r.pos_enu_m[r.light_on] for r in plan.references]
    first = sorted(p[0, 0] for p in lit)
    np.testing.assert_allclose(np.diff(first), 7.0, atol=1e-9)
    for p in lit[1:]:
        np.testing.assert_allclose(p[:, 1:], lit[0][:, 1:], atol=1e-9)  # same north, same up


def test_split_shares_the_strokes_and_verifies_independently(tmp_path):
    out = tmp_path / "out"
    assert main(["plan", EXAMPLE, "--origin", ORIGIN, "--vehicles", "5", "--share", "split",
                 "--out", str(out)]) == 0
    s = _summary(out)
    assert s["swarm"]["share"] == "split" and sorted(s["swarm"]["work_index"]) == list(range(5))
    single = tmp_path / "one"
    assert main(["plan", EXAMPLE, "--origin", ORIGIN, "--out", str(single)]) == 0
    one = _summary(single)["vehicles"][0]
    # five drones drawing together finish the drawing sooner than one drone alone
    assert max(v["duration_s"] for v in s["vehicles"]) < one["duration_s"]


def test_custom_formation_file(tmp_path):
    f = tmp_path / "f.json"
    f.write_text(json.dumps({"offsets_enu_m": [[0, 0, 0], [8, 0, 0], [0, 0, 4]]}))
    out = tmp_path / "out"
    assert main(["plan", EXAMPLE, "--origin", ORIGIN, "--vehicles", "3", "--formation", str(f),
                 "--out", str(out)]) == 0
    assert _summary(out)["swarm"]["formation"] == "custom"


def test_an_obstacle_on_the_stroke_is_avoided(tmp_path):
    cfg = PlanConfig(origin=ORIGIN_PT)
    _, plan = plan_swarm_drawing(read_drawing(EXAMPLE), cfg, 1, SwarmConfig())
    ref = plan.references[0]
    lit = np.flatnonzero(ref.light_on)
    centre = ref.pos_enu_m[lit[len(lit) // 2]]
    obs = tmp_path / "obs.json"
    obs.write_text(json.dumps({"obstacles": [
        {"type": "sphere", "center_enu_m": centre.tolist(), "radius_m": 0.3},
        {"type": "ground", "z_m": 0.0}]}))
    out = tmp_path / "out"
    assert main(["plan", EXAMPLE, "--origin", ORIGIN, "--obstacles", str(obs),
                 "--out", str(out)]) == 0
    s = _summary(out)
    assert s["min_obstacle_clearance_m"] >= 0.75 and s["max_deviation_m"][0] > 0.3
    assert len(s["swarm"]["obstacles"]) == 2


def test_missions_fly_the_verified_trajectories(tmp_path):
    """The waypoints written for each vehicle stay close to the verified trajectory, so the
    separation proven for the trajectories carries over (up to the waypoint fit tolerance)."""
    cfg = PlanConfig(origin=ORIGIN_PT)
    result, plan = plan_swarm_drawing(read_drawing(EXAMPLE), cfg, 4,
                                      SwarmConfig(formation="line", spacing_m=7.0))
    again = check_separation([m.trajectory for m in result.missions], 1.5)
    assert again.min_separation_m == plan.min_separation_m
    for m in result.missions:
        wp = np.array([[it.x / 1e7, it.y / 1e7, it.z] for it in m.items if it.command == 16])
        enu = geodetic_to_enu(wp[:, 0], wp[:, 1], wp[:, 2], ORIGIN_PT)
        d = np.min(np.linalg.norm(enu[:, None, :] - m.trajectory.pos_enu_m[None], axis=2),
                   axis=1)
        assert d.max() < 0.1


def test_too_close_is_rejected_with_exit_2_and_nothing_written(tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["plan", EXAMPLE, "--origin", ORIGIN, "--vehicles", "3", "--formation-spacing",
                 "3", "--home-spacing", "3", "--min-separation", "4", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "separation: vehicles" in err and "(minimum 4" in err
    assert not out.exists()


def test_bad_swarm_input_exits_2(tmp_path, capsys):
    obs = tmp_path / "obs.json"
    obs.write_text(json.dumps({"obstacles": [{"type": "cone"}]}))
    out = tmp_path / "out"
    assert main(["plan", EXAMPLE, "--origin", ORIGIN, "--vehicles", "2", "--obstacles",
                 str(obs), "--out", str(out)]) == 2
    assert "obstacles[0]: unknown type 'cone'" in capsys.readouterr().err
    assert main(["plan", EXAMPLE, "--origin", ORIGIN, "--vehicles", "2", "--formation",
                 str(tmp_path / "nope.json"), "--out", str(out)]) == 2
    assert "cannot read" in capsys.readouterr().err
    assert main(["plan", EXAMPLE, "--origin", ORIGIN, "--vehicles", "0", "--out",
                 str(out)]) == 2
    assert not out.exists()
