"""Vehicles addressed by (network, system id), flown as a user flies them (issue 17): `dronepaint
plan` puts 2 × 3 vehicles on two MAVLink networks with the same system ids 1..3, one
`dronepaint sim` per network stands them at their homes, one `dronepaint fly --network …` flies
them; judged from the sims' own logs: each vehicle lit its own stroke and no other."""

from __future__ import annotations

import json

import numpy as np
import pymap3d
import pytest

from gcs_plugin.cli.flight_args import parse_networks
from gcs_plugin.errors import UsageError, WorldMismatch
from gcs_plugin.links.base import PositionSample
from gcs_plugin.preflight.home_check import pair_by_network
from gcs_plugin.swarm.fly_options import VehiclePlan
from mission.model import GeoPoint
from tests.gcs_plugin.network_show import ORIGIN, fly_show, plan_show, strokes_flown
from tests.gcs_plugin.sim_helpers import async_test
from tests.sim_log_checks import light_coverage, lit_stroke_points, read_rows

pytestmark = pytest.mark.timeout(300)


@pytest.mark.parametrize("links", ["auto", "pymavlink"])
def test_two_networks_with_colliding_system_ids_each_vehicle_flies_its_own_stroke(
        tmp_path, links):
    plan_dir = plan_show(tmp_path, 6, 3)
    plan = json.loads((plan_dir / "summary.json").read_text())
    addr = {v["id"]: (v["network"], v["system_id"]) for v in plan["vehicles"]}
    assert addr == {1: (0, 1), 2: (0, 2), 3: (0, 3), 4: (1, 1), 5: (1, 2), 6: (1, 3)}
    run = fly_show(plan_dir, tmp_path, speedup=5.0, fly_args=("--mavsdk", links))
    assert run.fly.returncode == 0, run.fly.stdout + run.fly.stderr[-3000:]
    s = run.summary
    assert s["failed"] == [] and len(s["vehicles"]) == 6
    by_id = {v["id"]: v for v in s["vehicles"]}
    # the ground station told the two vehicles with system id 1 apart by their network
    assert by_id[1]["vehicle"] == "px4:1" and by_id[4]["vehicle"] == "px4:net1:1"
    assert {(v["network"], v["system_id"]) for v in s["vehicles"]} == set(addr.values())
    assert s["slots"]["networks"] == {by_id[i]["vehicle"]: addr[i][0] for i in by_id}
    # the sims' own logs: log (network, id) lit the stroke of the plan with that address only
    logs = {i: read_rows(run.sim_log_of(*addr[i])) for i in addr}
    strokes = {i: lit_stroke_points(plan_dir / f"vehicle_{i}.trajectory.csv") for i in addr}
    # (mission mode: PX4 flies its waypoints within ~0.2 m, the copies are 8 m apart)
    cover = np.array([[light_coverage(logs[i], strokes[j], ORIGIN, near_m=0.3)["coverage"]
                       for j in addr] for i in addr])
    assert np.all(np.diag(cover) >= 0.9), cover
    assert np.all(cover[~np.eye(6, dtype=bool)] == 0.0), cover
    for i, c in strokes_flown(run).items():
        assert c["stray_share"] <= 0.05, (i, c)
        assert read_rows(run.sim_log_of(*addr[i]))[-1]["armed"] == "0"  # landed at the end


class _Standing:
    """A link that only says where it stands (what the home check reads)."""

    def __init__(self, name: str, at: GeoPoint) -> None:
        self.name, self.at, self.closed = name, at, False

    async def connect(self, timeout_s: float = 20.0) -> None:
        pass

    async def close(self) -> None:
        self.closed = True

    async def positions(self):
        p = self.at
        yield PositionSample(0.0, p.lat_deg, p.lon_deg, p.alt_amsl_m, 0.0, None)


def _at(east_m: float) -> GeoPoint:
    lat, lon, alt = pymap3d.enu2geodetic(east_m, 0.0, 0.0, *ORIGIN)
    return GeoPoint(float(lat), float(lon), float(alt))


def _plans() -> dict:
    # network 0: vehicles 1, 2 at 0 m, 8 m; network 1: vehicles 3, 4 at 16 m, 24 m
    return {i: VehiclePlan(i, (), _at(8.0 * (i - 1)), 1.0, network=(i - 1) // 2,
                           system_id_in_plan=(i - 1) % 2 + 1) for i in (1, 2, 3, 4)}


@async_test
async def test_vehicles_are_matched_to_the_slots_of_their_own_network_only():
    links = {0: [_Standing("px4:1", _at(8.0)), _Standing("px4:2", _at(0.0))],
             1: [_Standing("px4:net1:1", _at(24.0)), _Standing("px4:net1:2", _at(16.0))]}
    pairs, slots = await pair_by_network(links, _plans(), tolerance_m=1.0)
    assert slots.slots == {"px4:1": 2, "px4:2": 1, "px4:net1:1": 4, "px4:net1:2": 3}
    assert slots.to_json()["networks"] == {"px4:1": 0, "px4:2": 0, "px4:net1:1": 1,
                                           "px4:net1:2": 1}
    assert {(p.vehicle_id, link.name) for p, link in pairs} == {
        (2, "px4:1"), (1, "px4:2"), (4, "px4:net1:1"), (3, "px4:net1:2")}
    # a network-1 vehicle standing on a network-0 home is not taken for that slot
    wrong = {0: [_Standing("a", _at(8.0)), _Standing("b", _at(0.0))],
             1: [_Standing("c", _at(0.0)), _Standing("d", _at(16.0))]}
    with pytest.raises(WorldMismatch, match=r"network 1: 2 vehicle\(s\) not where") as exc:
        await pair_by_network(wrong, _plans(), tolerance_m=1.0)
    assert "c stands 16.00 m from the home of plan vehicle_3" in str(exc.value)
    assert "network 0" not in str(exc.value)
    assert all(link.closed for net in wrong.values() for link in net)


@async_test
async def test_a_plan_network_without_links_is_refused_unless_its_slots_are_skipped():
    only0 = {0: [_Standing("px4:1", _at(0.0)), _Standing("px4:2", _at(8.0))]}
    with pytest.raises(WorldMismatch, match=r"network 1: the plan's vehicles \[3, 4\]"):
        await pair_by_network(only0, _plans(), tolerance_m=1.0)
    assert all(link.closed for link in only0[0])
    pairs, slots = await pair_by_network(
        {0: [_Standing("px4:1", _at(0.0)), _Standing("px4:2", _at(8.0))]}, _plans(),
        tolerance_m=1.0, skip=[3, 4])
    assert sorted(p.vehicle_id for p, _ in pairs) == [1, 2] and slots.skipped == (3, 4)
    with pytest.raises(WorldMismatch, match="network 5: the plan has no vehicle on it"):
        await pair_by_network({5: [_Standing("x", _at(0.0))]}, _plans(), skip=[1, 2, 3, 4])


def test_network_options_are_checked_before_any_link_is_opened():
    assert parse_networks(None, "14540-14541", ["1=15540-15541", "2=udpin://0.0.0.0:9"]) == {
        0: ["udpin://0.0.0.0:14540", "udpin://0.0.0.0:14541"],
        1: ["udpin://0.0.0.0:15540", "udpin://0.0.0.0:15541"], 2: ["udpin://0.0.0.0:9"]}
    for bad, needle in ((["0=1-2"], "given twice"), (["x=1"], "N=PORTS"),
                        (["1=14540"], "more than one vehicle"), ([], None)):
        with pytest.raises(UsageError, match=needle or "no vehicles"):
            parse_networks(None, "14540" if bad else None, bad)


def _all_flew_their_strokes(run) -> None:
    assert run.fly.returncode == 0, run.fly.stdout[-2000:] + run.fly.stderr[-3000:]
    s = run.summary
    assert s["failed"] == [] and all(v["ok"] for v in s["vehicles"])
    bad = {i: c for i, c in strokes_flown(run).items()
           if not (c["coverage"] >= 0.9 and c["stray_share"] <= 0.05)}
    assert not bad, f"{len(bad)} vehicles did not light their own stroke: {list(bad.items())[:3]}"
    print(f"fly {run.fly_wall_s:.0f} s wall, {run.fly_cpu_s:.0f} s CPU; sims {run.sims}; "
          f"load {run.uptime}")


@pytest.mark.slow
@pytest.mark.timeout(1800)
def test_300_vehicles_on_2_networks_fly_one_plan_from_one_fly(tmp_path):
    """Issue 17: 2 networks of 150, three sim processes per network (this shared 2-core
    machine does not hold 300 simulated vehicles at real time: mission mode is timed by the
    vehicles, so the sims run at a quarter of it; at half, under load 7-8, they fell 14-28 s
    behind and the vehicles dropped out), one fly; every vehicle's own sim log shows its own
    stroke."""
    plan_dir = plan_show(tmp_path, 300, 150)
    run = fly_show(plan_dir, tmp_path, parts=3, speedup=0.25, timeout_s=1500)
    _all_flew_their_strokes(run)
    assert {v["network"] for v in run.summary["vehicles"]} == {0, 1}


@pytest.mark.slow
@pytest.mark.timeout(1200)
def test_100_vehicles_in_one_fly_at_real_time(tmp_path):
    """Issue 17: 100 vehicles on one network, the sims at real time (three processes), one fly
    (pymavlink: past 12 vehicles); how well real time held is measured in
    bench/bench_fly_scale.py."""
    plan_dir = plan_show(tmp_path, 100, 250)
    run = fly_show(plan_dir, tmp_path, parts=3, speedup=1.0, timeout_s=1000)
    _all_flew_their_strokes(run)
