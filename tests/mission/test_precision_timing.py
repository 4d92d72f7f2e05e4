"""px4_tuning's PX4-aware stroke time and the drag lead of the offboard schedule (pure)."""

import math

import numpy as np
import pytest

from mission.errors import PlanError
from mission.px4_tuning import (
    APPROACH_K_XY,
    APPROACH_K_Z,
    PX4_DEFAULTS,
    STOP_SETTLE_S,
    px4_params_for,
    px4_stroke_time_s,
    rest_to_rest_time_s,
    stop_run_time_s,
)
from mission.setpoints import offboard_setpoints
from mission.waypoints import choose_waypoints
from tests.mission.helpers import SQUARE_ENU, timed


def test_rest_to_rest_long_run_is_cruise_plus_one_ramp():
    v, a, j = 1.0, 4.0, 6.0
    # v·j = 6 < a² = 16: the ramp never reaches a, it takes 2·sqrt(v/j)
    t_ramp = 2 * math.sqrt(v / j)
    assert rest_to_rest_time_s(6.0, v, a, j) == pytest.approx(6.0 / v + t_ramp)
    # v·j ≥ a²: trapezoidal acceleration, ramp v/a + a/j
    v, a, j = 3.0, 2.0, 4.0
    assert rest_to_rest_time_s(20.0, v, a, j) == pytest.approx(20.0 / v + v / a + a / j)


def test_rest_to_rest_short_runs_are_continuous_and_monotonic():
    v, a, j = 2.0, 2.0, 4.0  # v·j ≥ a²: the ramp reaches a
    d = np.linspace(0.01, 3.0, 300)
    t = np.array([rest_to_rest_time_s(x, v, a, j) for x in d])
    assert np.all(np.diff(t) > 0)
    # the two branches meet where the run is just long enough to reach v: 2 · ramp distance
    ramp_t = v / a + a / j
    switch = v * ramp_t
    lo, hi = (rest_to_rest_time_s(switch * f, v, a, j) for f in (1 - 1e-6, 1 + 1e-6))
    assert lo == pytest.approx(hi, abs=1e-4) and hi == pytest.approx(2 * ramp_t, abs=1e-4)
    # a short run never reaches full speed: slower than cruise + ramp would say
    assert t[0] > 0.01 / 2.0
    assert rest_to_rest_time_s(0.0, 1.0, 3.0, 4.0) == 0.0


def test_stop_run_is_ramp_cruise_and_first_order_approach():
    v, a, j, r = 1.0, 4.0, 6.0, 0.3
    tau = APPROACH_K_XY * a / j  # 1.47 s: a·τ > v, so the braking is the approach alone
    t_ramp, d_ramp = 2 * math.sqrt(v / j), math.sqrt(v / j) * v  # v·j < a²
    d_brake = v * tau  # speed = distance to go / τ from v down to the acceptance radius
    expect = t_ramp + (6.0 - d_ramp - d_brake) / v + tau * math.log(d_brake / r) + STOP_SETTLE_S
    assert stop_run_time_s(6.0, v, a, j, r) == pytest.approx(expect)
    # fast: first at the acceleration limit down to a·τ, then the approach
    v, a, j = 3.0, 2.0, 8.0
    tau = APPROACH_K_XY * a / j
    d0 = (v * v + (a * tau) ** 2) / (2 * a)
    t_ramp, d_ramp = v / a + a / j, v * (v / a + a / j) / 2
    t_brake = (v - a * tau) / a + tau * math.log(a * tau * tau / r)
    assert stop_run_time_s(20.0, v, a, j, r) == pytest.approx(
        t_ramp + (20.0 - d_ramp - d0) / v + t_brake + STOP_SETTLE_S)
    # slower than the time-optimal rest-to-rest profile, and continuous for short runs
    v, a, j = 1.0, 4.0, 6.0
    assert stop_run_time_s(6.0, v, a, j, r) > rest_to_rest_time_s(6.0 - r, v, a, j)
    d = np.linspace(0.31, 3.0, 200)
    t = np.array([stop_run_time_s(x, v, a, j, r) for x in d])
    assert np.all(np.diff(t) > 0) and np.max(np.diff(t)) < 0.2
    assert stop_run_time_s(0.2, v, a, j, r) == 0.0  # already within the acceptance radius


def test_square_stroke_time_counts_four_stops():
    wp = choose_waypoints(timed(SQUARE_ENU, speed=1.0))
    p = px4_params_for(wp)
    j, a, r_z = p["MPC_JERK_AUTO"], p["MPC_ACC_HOR"], p["NAV_MC_ALT_RAD"]
    side = stop_run_time_s(6.0, 1.0, a, j, 0.3)
    up = stop_run_time_s(6.0, p["MPC_Z_V_AUTO_UP"], PX4_DEFAULTS["MPC_ACC_UP_MAX"], j, r_z,
                         APPROACH_K_Z)
    dn = stop_run_time_s(6.0, p["MPC_Z_V_AUTO_DN"], PX4_DEFAULTS["MPC_ACC_DOWN_MAX"], j, r_z,
                         APPROACH_K_Z)
    assert px4_stroke_time_s(wp) == pytest.approx(2 * side + up + dn)
    # more than length / speed, and PX4's default jerk makes it slower still
    assert px4_stroke_time_s(wp) > 24.0
    slow = dict(p, MPC_JERK_AUTO=4.0)
    assert px4_stroke_time_s(wp, slow) > px4_stroke_time_s(wp)


def test_painting_params_stay_in_px4_ranges_and_scale_with_speed():
    for v in (0.3, 0.5, 1.0, 2.0, 5.0):
        wp = choose_waypoints(timed(SQUARE_ENU, speed=v))
        p = px4_params_for(wp)
        assert 0.5 <= p["MPC_Z_V_AUTO_UP"] <= 3.0 and p["MPC_Z_V_AUTO_DN"] == p["MPC_Z_V_AUTO_UP"]
        # the Z speeds follow the fastest lit leg, within PX4's range
        v_leg = float(wp.leg_speed_m_s.max())
        assert p["MPC_Z_V_AUTO_UP"] == pytest.approx(min(max(v_leg, 0.5), 3.0), abs=1e-3)
        assert 0.0 < p["MPC_XY_P"] <= 2.0
        assert 2.0 <= p["MPC_ACC_HOR"] <= 5.0
        assert 1.0 <= p["MPC_JERK_AUTO"] <= 8.0


def test_drag_lead_uses_the_velocity_ahead():
    traj = timed(SQUARE_ENU)
    a = offboard_setpoints(traj, 20, max_acc_m_s2=2.0)
    b = offboard_setpoints(traj, 20, max_acc_m_s2=2.0, drag_coeff=1.0, drag_lead_s=0.25)
    ahead = np.array([np.interp(a.t_s + 0.25, a.t_s, a.vel_enu_m_s[:, k]) for k in range(3)]).T
    assert np.allclose(b.acc_enu_m_s2 - a.acc_enu_m_s2, ahead)
    # without drag the lead changes nothing
    c = offboard_setpoints(traj, 20, max_acc_m_s2=2.0, drag_lead_s=0.25)
    assert np.array_equal(a.acc_enu_m_s2, c.acc_enu_m_s2)
    with pytest.raises(PlanError, match="drag_lead_s"):
        offboard_setpoints(traj, 20, drag_coeff=1.0, drag_lead_s=-0.1)
