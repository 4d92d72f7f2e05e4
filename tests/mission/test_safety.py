import numpy as np
import pytest

from mission.config import Geofence, PlanConfig, SafetyLimits
from mission.errors import SafetyError
from mission.geo import enu_to_geodetic
from mission.model import GeoPoint, Trajectory
from mission.pipeline import plan_missions
from mission.safety import check_mission, points_in_polygon
from tests.mission.helpers import ORIGIN, SQUARE_ENU, timed


def _fence_around(half_m: float, **kw) -> Geofence:
    corners = np.array([[-half_m, -half_m, 0], [half_m, -half_m, 0], [half_m, half_m, 0],
                        [-half_m, half_m, 0]])
    lat, lon, _ = enu_to_geodetic(corners, ORIGIN)
    return Geofence(polygon_latlon_deg=tuple(zip(lat.tolist(), lon.tolist(), strict=True)), **kw)


def _vm(traj, cfg):
    return plan_missions([traj], cfg, check=False).missions[0]


def test_points_in_polygon():
    sq = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float)
    pts = np.array([[0.5, 0.5], [1.5, 0.5], [-0.1, 0.2], [0.99, 0.01]])
    assert points_in_polygon(pts, sq).tolist() == [True, False, False, True]


def test_passing_plan_reports_every_check():
    cfg = PlanConfig(origin=ORIGIN, geofence=_fence_around(50.0, max_alt_rel_home_m=30))
    res = check_mission(_vm(timed(SQUARE_ENU), cfg), ORIGIN, cfg.limits, cfg.geofence)
    assert set(res) == {"item_count", "speed", "acceleration", "distance_from_home",
                        "min_altitude", "geofence", "battery"}
    assert all(v["ok"] for v in res.values())


@pytest.mark.parametrize("cfg_kw, check, field", [
    ({"geofence": _fence_around(5.0)}, "geofence", "t_s"),
    ({"geofence": _fence_around(50.0, max_alt_rel_home_m=12.0)}, "geofence_max_alt", "t_s"),
    ({"limits": SafetyLimits(max_speed_m_s=0.5)}, "speed", "t_s"),
    ({"limits": SafetyLimits(max_acc_m_s2=1.0)}, "acceleration", "t_s"),
    ({"limits": SafetyLimits(max_items=5)}, "item_count", "value"),
    ({"limits": SafetyLimits(max_distance_from_home_m=8.0)}, "distance_from_home", "t_s"),
    ({"limits": SafetyLimits(min_alt_rel_home_m=9.0)}, "min_altitude", "t_s"),
])
def test_each_violation_is_a_typed_error_with_vehicle_time_value_limit(cfg_kw, check, field):
    cfg = PlanConfig(origin=ORIGIN, **cfg_kw)
    vm = _vm(timed(SQUARE_ENU, speed=1.0, acc=1.5), PlanConfig(origin=ORIGIN))
    with pytest.raises(SafetyError) as ei:
        check_mission(vm, ORIGIN, cfg.limits, cfg.geofence)
    e = ei.value
    assert e.check == check and e.vehicle_id == 1
    assert getattr(e, field) is not None
    assert "vehicle 1" in str(e)
    if check != "geofence":
        assert e.limit is not None and e.value is not None


def test_waypoint_outside_fence_is_named_by_item():
    # the trajectory is inside but home (takeoff item) is outside the fence
    cfg = PlanConfig(origin=ORIGIN, home=GeoPoint(47.3990, 8.5456, 488.0),
                     geofence=_fence_around(30.0), limits=SafetyLimits(min_alt_rel_home_m=-50))
    vm = _vm(timed(SQUARE_ENU), cfg)
    with pytest.raises(SafetyError, match="mission item 0") as ei:
        check_mission(vm, ORIGIN, cfg.limits, cfg.geofence)
    assert ei.value.item == 0


def test_trajectory_that_jumps_is_caught():
    t = np.array([0.0, 1.0, 1.1, 2.0])
    p = np.array([[0, 0, 5], [1, 0, 5], [3, 0, 5], [4, 0, 5]], float)
    cfg = PlanConfig(origin=ORIGIN)
    vm = _vm(Trajectory(t, p, np.ones(4, bool)), cfg)
    with pytest.raises(SafetyError, match=r"speed 20\.000 m/s at t=1\.00 s"):
        check_mission(vm, ORIGIN, cfg.limits)
