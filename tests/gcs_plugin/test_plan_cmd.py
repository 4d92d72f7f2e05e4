import json
from pathlib import Path

import pytest

from gcs_plugin.cli.main import main
from mission.files import read_plan, read_wpl

EXAMPLE = str(Path(__file__).resolve().parents[2] / "mission" / "examples" / "square_circle.json")
ORIGIN = "47.397742,8.545594,488.0"


def test_plan_writes_plan_waypoints_and_summary(tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["plan", EXAMPLE, "--origin", ORIGIN, "--speed", "1.5", "--out", str(out)]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["summary.json", "vehicle_1.plan",
                                                     "vehicle_1.trajectory.csv",
                                                     "vehicle_1.waypoints"]
    summary = json.loads((out / "summary.json").read_text())
    v = summary["vehicles"][0]
    assert v["id"] == 1 and v["items"] > 10 and v["duration_s"] > 0 and v["length_m"] > 0
    assert len(v["bounds_enu_m"]) == 2
    plan = read_plan(out / "vehicle_1.plan")
    home, items = read_wpl(out / "vehicle_1.waypoints")
    assert plan.items == items and len(items) == v["items"] and home == plan.home
    assert any(it.command == 178 and it.param2 == 1.5 for it in items)
    assert "vehicle 1:" in capsys.readouterr().out
    # a second run replaces the directory as a whole
    assert main(["plan", EXAMPLE, "--origin", ORIGIN, "--out", str(out), "--alt-frame",
                 "relative", "--end", "rtl"]) == 0
    items2 = read_plan(out / "vehicle_1.plan").items
    assert items2[-1].command == 20 and all(it.frame in (2, 6) for it in items2)


@pytest.mark.parametrize("args, match", [
    (["--origin", "47.3,8.5"], "--origin must be LAT,LON,ALT_AMSL"),
    (["--origin", "97.3,8.5,400"], "out of range"),
    (["--origin", ORIGIN, "--speed", "-1"], "argument --speed: '-1' is not"),
    (["--origin", ORIGIN, "--base-alt", "-4.5", "--canvas-width", "2"], "below the minimum 1 m"),
])
def test_bad_input_exits_2_and_leaves_dir_untouched(tmp_path, capsys, args, match):
    out = tmp_path / "out"
    out.mkdir()
    (out / "keep.txt").write_text("previous result")
    assert main(["plan", EXAMPLE, *args, "--out", str(out)]) == 2
    assert match in capsys.readouterr().err
    assert [p.name for p in out.iterdir()] == ["keep.txt"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]  # no temp dirs left


def test_bad_files_exit_2_with_where(tmp_path, capsys):
    bad = tmp_path / "d.json"
    bad.write_text(json.dumps({"image_size_px": [640, 480], "strokes": [
        {"t_s": [0, 0.1, 0.05], "points_px": [[1, 1], [2, 2], [3, 3]]}]}))
    out = tmp_path / "out"
    assert main(["plan", str(bad), "--origin", ORIGIN, "--out", str(out)]) == 2
    assert "stroke 0, point 2: timestamp goes backwards" in capsys.readouterr().err
    assert not out.exists()
    fence = tmp_path / "fence.json"
    fence.write_text(json.dumps({"polygon_latlon_deg": [[47.3977, 8.5455], [47.3978, 8.5455],
                                                        [47.3978, 8.5456]]}))
    assert main(["plan", EXAMPLE, "--origin", ORIGIN, "--geofence", str(fence),
                 "--out", str(out)]) == 2
    assert "outside the geofence" in capsys.readouterr().err
    assert not out.exists()


def test_light_and_timing_options(tmp_path):
    out = tmp_path / "out"
    assert main(["plan", EXAMPLE, "--origin", ORIGIN, "--out", str(out), "--rgb-sets",
                 "5,6,7", "--light-command", "servo", "--pen-hold", "1.5",
                 "--transition-speed", "2", "--depth-span", "0"]) == 0
    items = read_plan(out / "vehicle_1.plan").items
    servos = {int(it.param1) for it in items if it.command == 183}
    assert servos == {9, 5, 6, 7}
    assert sum(1 for it in items if it.command == 16 and it.param1 == 1.5) == 2
    assert any(it.command == 178 and it.param2 == 2.0 for it in items)
    assert main(["plan", EXAMPLE, "--origin", ORIGIN, "--out", str(out)]) == 0
    items = read_plan(out / "vehicle_1.plan").items
    assert not any(it.command == 183 for it in items)            # PX4's way by default
    assert {it.param1 for it in items if it.command == 187} == {1.0, -1.0}
    assert main(["plan", EXAMPLE, "--origin", ORIGIN, "--out", str(out), "--rgb-sets",
                 "5,6"]) == 2
