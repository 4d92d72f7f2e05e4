import numpy as np
import pytest

from mission.config import PlanConfig, SafetyLimits
from mission.errors import InfeasibleError
from mission.px4_tuning import (
    APPROACH_K_XY,
    approach_tau_s,
    braking_distance_m,
    pass_speed_m_s,
    px4_params_for,
    speed_capped_legs,
)
from mission.simplify import fit_item_budget
from mission.waypoints import choose_waypoints
from tests.mission.helpers import ORIGIN, SQUARE_ENU, circle_enu, timed


def test_item_budget_raises_deviation_never_truncates():
    traj = timed(circle_enu(5.0, n=4000), speed=1.0)
    free = PlanConfig(origin=ORIGIN, max_deviation_m=0.005)
    _, items0, info0 = fit_item_budget(traj, free, ORIGIN)
    assert not info0["simplified"]
    budget = len(items0) // 2
    cfg = free.with_(limits=SafetyLimits(max_items=budget))
    wp, items, info = fit_item_budget(traj, cfg, ORIGIN)
    assert len(items) <= budget and info["simplified"]
    assert info["tolerance_m"] > 0.005
    assert info["max_deviation_m"] <= info["tolerance_m"] + 1e-9
    # the whole circle is still there: first and last waypoints are the stroke's ends
    assert np.allclose(wp.pos_enu_m[[0, -1]], traj.pos_enu_m[[0, -1]])
    with pytest.raises(InfeasibleError, match="exceed the limit of 8"):
        fit_item_budget(traj, cfg.with_(limits=SafetyLimits(max_items=8)), ORIGIN)


def test_pass_speed_is_the_speed_the_braking_model_stops_from():
    """(Against PX4 itself: tests/mission/test_px4_timing_traces.py.)"""
    d = np.array([0.25, 1.0, 6.0, 40.0])
    v = pass_speed_m_s(d, 3.0, 4.0)
    tau = approach_tau_s(3.0, 4.0, APPROACH_K_XY)
    assert np.allclose([braking_distance_m(x, 3.0, tau) for x in v], d)
    assert np.all(np.diff(v) > 0)
    # a higher jerk limit shortens the approach: faster through the same spacing
    assert np.all(pass_speed_m_s(d, 3.0, 8.0) > v)


def test_params_for_square_and_dense_curve():
    p = px4_params_for(choose_waypoints(timed(SQUARE_ENU, speed=1.0)))
    assert p == {"MPC_Z_V_AUTO_UP": 1.0, "MPC_Z_V_AUTO_DN": 1.0, "NAV_MC_ALT_RAD": 0.2,
                 "MPC_XY_CRUISE": 1.0, "MPC_XY_P": 1.8, "MPC_ACC_HOR": 4.0,
                 "MPC_JERK_AUTO": 6.0}
    # a horizontal circle at 1.5 m/s with waypoints ~0.6 m apart needs a higher jerk limit
    flat = circle_enu(6.0, n=4000, center=(0, 0, 10))[:, [0, 2, 1]]
    flat[:, 2] = 10.0
    wp = choose_waypoints(timed(flat, speed=1.5, acc=1.0), 0.3, 0.01)
    p = px4_params_for(wp)
    assert p["MPC_JERK_AUTO"] > 4.0
    assert speed_capped_legs(wp, p) <= speed_capped_legs(wp, {})
    assert speed_capped_legs(wp, {}) > 0
