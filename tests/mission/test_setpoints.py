import numpy as np
import pytest

from mission.errors import PlanError
from mission.setpoints import offboard_setpoints
from tests.mission.helpers import SQUARE_ENU, circle_enu, timed


def _consistent(s):
    dt = np.diff(s.t_s)[:, None]
    dp = np.diff(s.pos_enu_m, axis=0)
    dv = np.diff(s.vel_enu_m_s, axis=0)
    v_mid = 0.5 * (s.vel_enu_m_s[1:] + s.vel_enu_m_s[:-1])
    a_mid = 0.5 * (s.acc_enu_m_s2[1:] + s.acc_enu_m_s2[:-1])
    return np.abs(dp - v_mid * dt).max(), np.abs(dv - a_mid * dt).max()


def test_square_rest_to_rest_matches_the_measured_px4_schedule():
    s = offboard_setpoints(timed(SQUARE_ENU, speed=1.0), rate_hz=50, max_acc_m_s2=2.0)
    # 4 sides of 6 m at 1 m/s with raised-cosine ramps peaking at 2 m/s²: 24 + π s
    assert s.t_s[-1] == pytest.approx(24 + np.pi, abs=1e-6)
    assert s.rate_hz == pytest.approx(50.0)
    speed = np.linalg.norm(s.vel_enu_m_s, axis=1)
    assert speed.max() == pytest.approx(1.0)
    assert np.linalg.norm(s.acc_enu_m_s2, axis=1).max() <= 2.0 + 1e-6
    # at rest at every corner
    for c in SQUARE_ENU:
        k = np.argmin(np.linalg.norm(s.pos_enu_m - c, axis=1))
        assert speed[k] < 0.01
    ep, ev = _consistent(s)
    assert ep < 1e-3 and ev < 5e-3
    assert s.light_on.all()


def test_circle_feed_forward_is_consistent_and_within_limits():
    traj = timed(circle_enu(2.0), speed=1.0, acc=1.5)
    s = offboard_setpoints(traj, rate_hz=20, max_acc_m_s2=1.5)
    assert np.linalg.norm(s.acc_enu_m_s2, axis=1).max() <= 1.5 * 1.05
    ep, ev = _consistent(offboard_setpoints(traj, rate_hz=50, max_acc_m_s2=1.5))
    assert ep < 1e-3 and ev < 5e-3
    # the positions are on the planned path
    from mission.waypoints import polyline_deviation
    d = [np.linalg.norm(traj.pos_enu_m - p, axis=1).min() for p in s.pos_enu_m[::10]]
    assert max(d) < 0.03
    assert polyline_deviation(traj.pos_enu_m, np.arange(len(traj))).max() == 0


def test_drag_feed_forward_adds_velocity_term():
    traj = timed(SQUARE_ENU)
    a = offboard_setpoints(traj, 20, max_acc_m_s2=2.0)
    b = offboard_setpoints(traj, 20, max_acc_m_s2=2.0, drag_coeff=1.0, drag_lead_s=0.0)
    assert np.allclose(b.acc_enu_m_s2 - a.acc_enu_m_s2, a.vel_enu_m_s)
    assert np.array_equal(a.pos_enu_m, b.pos_enu_m)


def test_curvature_profile_follows_trajectory_timing():
    traj = timed(SQUARE_ENU, speed=1.0)
    s = offboard_setpoints(traj, 20, profile="curvature")
    assert s.t_s[-1] == pytest.approx(traj.duration_s)
    k = len(s) // 7
    i = np.searchsorted(traj.t_s, s.t_s[k])
    assert np.linalg.norm(s.pos_enu_m[k] - traj.pos_enu_m[i]) < 0.06


def test_bad_arguments():
    traj = timed(SQUARE_ENU)
    for kw in ({"rate_hz": 0.5}, {"profile": "fast"}, {"max_acc_m_s2": 0}, {"drag_coeff": -1}):
        with pytest.raises(PlanError):
            offboard_setpoints(traj, **kw)
