"""`dronepaint fly` argument handling and plan matching (no vehicles needed)."""

from __future__ import annotations

import pytest

from gcs_plugin.cli.flight_args import parse_urls
from gcs_plugin.cli.fly_plans import load_plans, match_plans
from gcs_plugin.cli.main import main
from gcs_plugin.errors import UsageError


def test_parse_ports_and_connect():
    ports = (14540, 14541, 14542)
    assert parse_urls(None, "14540-14542") == [f"udpin://0.0.0.0:{p}" for p in ports]
    assert parse_urls(None, "15000") == ["udpin://0.0.0.0:15000"]
    assert parse_urls("udpin://0.0.0.0:1,udpout://10.0.0.2:2", None) == [
        "udpin://0.0.0.0:1", "udpout://10.0.0.2:2"]


@pytest.mark.parametrize("connect, ports, msg", [
    (None, "14542-14540", "increasing"), (None, "abc", "expected A or A-B"),
    ("localhost:14540", None, "not a URL"), (None, "1-9999", "more than")])
def test_bad_urls_are_usage_errors(connect, ports, msg):
    with pytest.raises(UsageError, match=msg):
        parse_urls(connect, ports)


def test_match_by_system_id_else_in_order():
    plans = {1: "a", 2: "b", 3: "c"}
    assert match_plans(plans, [3, 1]) == [3, 1]
    assert match_plans(plans, [7, 1]) == [1, 2]
    with pytest.raises(UsageError, match="4 vehicles but only 3 plans"):
        match_plans(plans, [1, 2, 3, 4])


def test_missing_plan_dir_exit_code_2(tmp_path, capsys):
    assert main(["fly", str(tmp_path / "nope"), "--ports", "15000"]) == 2
    assert "not a directory" in capsys.readouterr().err
    assert main(["fly", str(tmp_path), "--ports", "15000"]) == 2
    assert "no vehicle_<id>.plan" in capsys.readouterr().err


def test_load_plans_reads_plan_files(tmp_path):
    from mission.files import plan_to_text
    from mission.model import GeoPoint, MissionItem

    home = GeoPoint(47.397742, 8.545594, 488.0)
    items = (MissionItem(seq=0, frame=5, command=16, param2=0.3, x=473977420, y=85455940, z=493.0),
             MissionItem(seq=1, frame=5, command=16, param2=0.3, x=473977520, y=85455940, z=493.0))
    (tmp_path / "vehicle_2.plan").write_text(plan_to_text(items, home, 1.5, 1.5))
    (tmp_path / "vehicle_10.plan").write_text(plan_to_text(items, home, 1.5, 1.5))
    plans = load_plans(tmp_path)
    assert list(plans) == [2, 10]
    assert plans[2].items[1].x == 473977520
    assert plans[10].cruise_speed_m_s == 1.5
