"""`dronepaint plan` gives every vehicle a MAVLink address (network, system id; issue 17): in
its .plan and in summary.json, by the show-scale writer and the plain one alike."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from gcs_plugin.plan_io.show_files import write_show_files
from mission.config import PlanConfig
from mission.files import plan_to_text, read_drawing, read_plan
from mission.formation import formation_offsets
from mission.model import GeoPoint
from mission.networks import assign_addresses
from mission.show_pipeline import plan_show_drawing
from mission.swarm import SwarmConfig

REPO = Path(__file__).resolve().parents[2]
DRONEPAINT = str(Path(sys.executable).parent / "dronepaint")
EXAMPLE = str(REPO / "mission" / "examples" / "square_circle.json")
ORIGIN = "47.397742,8.545594,488.0"


def test_show_files_carry_each_members_own_address_as_the_reference_writer(tmp_path):
    cfg = PlanConfig(origin=GeoPoint(47.397742, 8.545594, 488.0))
    sw = SwarmConfig(formation="grid", spacing_m=8.0, formation_plane="horizontal")
    result, plan = plan_show_drawing(read_drawing(EXAMPLE), cfg, 12, sw,
                                     homes_enu_m=formation_offsets("grid", 12, 8.0))
    addresses = assign_addresses([vm.vehicle_id for vm in result.missions], per_network=5)
    write_show_files(tmp_path, plan, result.missions, (), addresses=addresses)
    seen = set()
    for vm in result.missions:
        a = addresses[vm.vehicle_id]
        text = (tmp_path / f"vehicle_{vm.vehicle_id}.plan").read_text()
        assert text == plan_to_text(vm.items, vm.home, vm.cruise_speed_m_s, vm.cruise_speed_m_s,
                                    (), mavlink=(a.network, a.system_id))
        seen.add(read_plan(tmp_path / f"vehicle_{vm.vehicle_id}.plan").mavlink)
    assert seen == {(0, 1), (0, 2), (0, 3), (0, 4), (0, 5), (1, 1), (1, 2), (1, 3), (1, 4),
                    (1, 5), (2, 1), (2, 2)}


def test_plan_writes_networks_into_summary_and_every_plan(tmp_path):
    out = tmp_path / "p"
    r = subprocess.run([DRONEPAINT, "plan", EXAMPLE, "--origin", ORIGIN, "--vehicles", "6",
                        "--vehicles-per-network", "3", "--formation", "grid",
                        "--formation-plane", "horizontal", "--out", str(out)],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    s = json.loads((out / "summary.json").read_text())
    assert [n["vehicle_ids"] for n in s["networks"]] == ["1-3", "4-6"]
    for v in s["vehicles"]:
        expect = ((v["id"] - 1) // 3, (v["id"] - 1) % 3 + 1)
        assert (v["network"], v["system_id"]) == expect
        assert read_plan(out / f"vehicle_{v['id']}.plan").mavlink == expect
