import numpy as np
import pytest

from mission.crazyflie_trajectory import plan_crazyflie_trajectory
from mission.errors import PlanError, SafetyError, SeparationError
from mission.indoor import FlightBox, IndoorLimits, check_indoor
from mission.model import Trajectory
from mission.timing import time_path


def circle(cx, cz=1.2, r=0.4, n=200, speed=0.5):
    th = np.linspace(0, 2 * np.pi, n)
    p = np.column_stack([cx + r * np.cos(th), np.zeros(n), cz + r * np.sin(th)])
    t = time_path(p, speed, 2.0)
    return Trajectory(t_s=t, pos_enu_m=p, light_on=np.ones(n, bool))


def test_two_circles_pass_and_report():
    trajs = [circle(-0.5), circle(0.5)]
    plans = [plan_crazyflie_trajectory(t) for t in trajs]
    s = check_indoor(trajs, plans=plans)
    assert s["min_separation_m"] == pytest.approx(1.0, abs=0.01)  # same phase: always 1 m apart
    assert set(s["vehicles"]) == {1, 2}
    assert s["vehicles"][1]["max_speed_m_s"] <= 0.5 + 1e-6


def test_separation_violation_names_both_drones():
    with pytest.raises(SeparationError) as e:
        check_indoor([circle(-0.1), circle(0.1)], vehicle_ids=[7, 9])
    assert e.value.limit == 0.3 and e.value.vehicle_id in (7, 9)


def test_box_violation_names_vehicle_axis_and_limit():
    lim = IndoorLimits(box=FlightBox((-1, -1, 0), (1, 1, 1.5)))
    with pytest.raises(SafetyError, match=r"vehicle 2 .* z=") as e:
        check_indoor([circle(0.0, cz=0.8, r=0.2), circle(0.0, cz=1.2, r=0.3)], lim,
                     vehicle_ids=[1, 2], )  # fmt: skip
    assert e.value.check == "flight_box" and e.value.limit == pytest.approx(1.3)


def test_speed_limit_and_parsing():
    p = np.column_stack([np.linspace(-1, 1, 50), np.zeros(50), np.full(50, 1.0)])
    fast = Trajectory(t_s=time_path(p, 2.0, 3.0), pos_enu_m=p, light_on=np.ones(50, bool))
    with pytest.raises(SafetyError, match="speed"):
        check_indoor([fast])
    assert FlightBox.parse("-3,-3,0,3,3,2") == FlightBox((-3, -3, 0), (3, 3, 2))
    with pytest.raises(PlanError):
        FlightBox.parse("1,2,3")
    with pytest.raises(PlanError):
        FlightBox((0, 0, 0), (0, 1, 1))
