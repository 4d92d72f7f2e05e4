"""Pure parts of gcs_plugin.swarm.execution / flight_record: corridor, path from items, schedule."""

from __future__ import annotations

import numpy as np
import pymap3d
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gcs_plugin.links.base import PositionSample
from gcs_plugin.swarm.execution import Corridor, Schedule
from gcs_plugin.swarm.flight_record import deviation_stats
from mission.mission_paths import path_from_items, trajectory_from_path, waypoint_plan_from_items
from mission.model import GeoPoint, MissionItem
from tests.geometry_oracle import distance_to_polyline as oracle

ORIGIN = GeoPoint(47.397742, 8.545594, 488.0)


def _wp(seq, e, n, u, frame=5, home=ORIGIN):
    lat, lon, alt = pymap3d.enu2geodetic(e, n, u, ORIGIN.lat_deg, ORIGIN.lon_deg, ORIGIN.alt_amsl_m)
    z = alt if frame == 5 else alt - home.alt_amsl_m
    return MissionItem(seq=seq, frame=frame, command=16, param2=0.3, x=round(lat * 1e7),
                       y=round(lon * 1e7), z=float(z))


@settings(max_examples=50, deadline=None)
@given(st.lists(st.tuples(*[st.floats(-50, 50)] * 3), min_size=1, max_size=8),
       st.tuples(*[st.floats(-50, 50)] * 3))
def test_corridor_distance_is_the_distance_to_the_planned_polyline(path, p):
    c = Corridor(np.array(path), corridor_m=1.0)
    assert c.distance_m(p) == pytest.approx(oracle(np.array([p]), np.array(path))[0], abs=1e-9)


def test_deviation_stats():
    path = np.array([[0, 0, 0], [10, 0, 0]], float)
    flown = np.array([[1, 0.1, 0], [2, -0.3, 0], [3, 0, 0.4]])
    s = deviation_stats(flown, path)
    assert s.n_samples == 3
    assert s.mean_m == pytest.approx((0.1 + 0.3 + 0.4) / 3)
    assert s.max_m == pytest.approx(0.4)


def test_path_from_items_roundtrips_enu_in_both_frames():
    home = GeoPoint(ORIGIN.lat_deg, ORIGIN.lon_deg, 490.0)
    items = [MissionItem(seq=0, frame=6, command=22, z=5.0),
             _wp(1, 0, 0, 5), _wp(2, 3, 0, 5, frame=6, home=home),
             MissionItem(seq=3, frame=2, command=178, param2=1.0), _wp(4, 3, 0, 8)]
    path = path_from_items(items, ORIGIN, home)
    np.testing.assert_allclose(path, [[0, 0, 5], [3, 0, 5], [3, 0, 8]], atol=0.02)
    with pytest.raises(ValueError, match="item 2: relative altitude needs the home"):
        path_from_items(items, ORIGIN, None)


def test_waypoint_plan_from_items_speeds_light_corners():
    items = [_wp(0, 0, 0, 5), MissionItem(seq=1, frame=2, command=178, param1=1, param2=2.0),
             MissionItem(seq=2, frame=2, command=187, param1=1.0, param2=float("nan")),
             _wp(3, 4, 0, 5), _wp(4, 8, 0, 5), _wp(5, 8, 0, 9),
             MissionItem(seq=6, frame=2, command=187, param1=-1.0), _wp(7, 0, 0, 9)]
    wp = waypoint_plan_from_items(items, ORIGIN, ORIGIN, cruise_speed_m_s=1.0)
    assert len(wp) == 5
    np.testing.assert_allclose(wp.leg_speed_m_s, [2, 2, 2, 2])
    assert wp.leg_light_on.tolist() == [True, True, True, False]
    assert wp.corner.tolist() == [True, False, True, True, True]


def test_corridor_check_reports_distance_outside():
    c = Corridor(np.array([[0, 0, 5], [10, 0, 5]], float), corridor_m=1.0)
    inside = PositionSample(0.0, None, None, None, None, (5.0, 0.5, 5.0))
    outside = PositionSample(0.0, None, None, None, None, (5.0, 0.0, 7.5))
    unknown = PositionSample(0.0, None, None, None, None, None)
    assert c.check(inside) is None
    assert c.check(outside) == pytest.approx(1.5)
    assert c.check(unknown) is None


def test_schedule_interpolates_and_clamps():
    s = Schedule(np.array([0.0, 1.0, 2.0]), np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0]], float),
                 np.array([[0, 0, 0], [1, 0, 0], [0, 0, 0]], float), np.zeros((3, 3)))
    p, v, _ = s.at(0.5)
    assert p == pytest.approx((0.5, 0, 0)) and v == pytest.approx((0.5, 0, 0))
    assert s.at(-1)[0] == pytest.approx((0, 0, 0))
    assert s.at(5)[0] == pytest.approx((1, 1, 0))


def test_trajectory_from_path_constant_speed_drops_repeats():
    tr = trajectory_from_path(np.array([[0, 0, 0], [0, 0, 0], [2, 0, 0], [2, 2, 0]], float), 0.5)
    assert len(tr) == 3
    np.testing.assert_allclose(tr.t_s, [0, 4, 8])
