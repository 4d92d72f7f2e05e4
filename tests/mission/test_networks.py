"""MAVLink addresses of a plan's vehicles (`mission.networks`) and their place in the files."""

from __future__ import annotations

import pytest

from mission.errors import MissionFileError, PlanError
from mission.files import plan_from_text, plan_to_text
from mission.model import GeoPoint, MissionItem
from mission.networks import (
    MavlinkAddress,
    address_of,
    assign_addresses,
    by_network,
    networks_summary,
)

HOME = GeoPoint(47.397742, 8.545594, 488.0)
ITEM = MissionItem(seq=0, frame=6, command=16, x=473977420, y=85455940, z=5.0, current=True)


def test_up_to_one_network_the_vehicle_ids_are_the_system_ids():
    a = assign_addresses(range(1, 251))
    assert {x.network for x in a.values()} == {0}
    assert all(a[v].system_id == v for v in a)


def test_more_than_250_vehicles_fill_networks_of_250_in_id_order():
    a = assign_addresses(range(1, 601))
    assert a[250] == MavlinkAddress(0, 250)
    assert a[251] == MavlinkAddress(1, 1)
    assert a[600] == MavlinkAddress(2, 100)
    for net, vids in by_network(a).items():
        sids = [a[v].system_id for v in vids]
        assert sids == list(range(1, len(vids) + 1)), net  # unique, 1..n, within each network
    assert len(by_network(a)) == 3


def test_vehicles_per_network_splits_a_small_plan_and_ids_collide_across_networks():
    a = assign_addresses([1, 2, 3, 4, 5, 6], per_network=3)
    assert [a[v] for v in (1, 4)] == [MavlinkAddress(0, 1), MavlinkAddress(1, 1)]
    assert networks_summary(a) == [
        {"network": 0, "vehicles": 3, "system_ids": "1-3", "vehicle_ids": "1-3"},
        {"network": 1, "vehicles": 3, "system_ids": "1-3", "vehicle_ids": "4-6"}]


def test_bad_assignments_are_refused():
    with pytest.raises(PlanError, match="per network"):
        assign_addresses([1, 2], per_network=251)
    with pytest.raises(PlanError, match="unique"):
        assign_addresses([1, 1])
    with pytest.raises(PlanError, match="more than one vehicle"):
        by_network({1: MavlinkAddress(0, 3), 2: MavlinkAddress(0, 3)})


def test_a_plan_from_before_networks_is_network_0_with_its_vehicle_id():
    assert address_of(7, None, None) == MavlinkAddress(0, 7)
    assert address_of(700, 2, 200) == MavlinkAddress(2, 200)
    with pytest.raises(PlanError, match="no MAVLink address"):
        address_of(700, None, None)


def test_the_address_round_trips_through_a_plan_file_and_bad_ones_are_file_errors():
    text = plan_to_text([ITEM], HOME, 1.0, 1.0, mavlink=(1, 7))
    assert '"systemId": 7' in text
    assert plan_from_text(text).mavlink == (1, 7)
    assert plan_from_text(plan_to_text([ITEM], HOME, 1.0, 1.0)).mavlink is None
    for bad in ('"systemId": 0', '"systemId": 256', '"systemId": "7"', '"systemId": true'):
        with pytest.raises(MissionFileError, match="system_id"):
            plan_from_text(text.replace('"systemId": 7', bad))
    with pytest.raises(MissionFileError, match="network"):
        plan_from_text(text.replace('"network": 1', '"network": -1'))
