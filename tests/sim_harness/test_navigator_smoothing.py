"""PX4's trajectory math as re-implemented in sim_harness.position_smoothing."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sim_harness.position_smoothing import (
    AxisSmoother,
    PositionSmoother,
    max_speed_from_distance,
    max_speed_in_turn,
    xy_speed_from_waypoints,
)


@pytest.mark.parametrize(("d", "v"), [(0.25, 0.16), (1.0, 0.62), (6.0, 3.0)])
def test_speed_cap_from_spacing_matches_design_figures(d, v):
    assert max_speed_from_distance(4.0, 3.0, d, 0.0) == pytest.approx(v, abs=0.005)


def test_speed_in_turn():
    # 90 degree corner inside a 1 m acceptance radius at 1.5 m/s^2: sqrt(a r tan(45))
    assert max_speed_in_turn(math.pi / 2, 1.5, 1.0) == pytest.approx(math.sqrt(1.5))
    assert max_speed_in_turn(math.pi - 1e-6, 1.5, 1.0) > 100.0  # straight on: no limit


def test_waypoints_closer_than_acceptance_force_a_stop():
    kw = dict(max_acc_m_s2=3.0, max_jerk_m_s3=4.0, cruise_speed_m_s=5.0, turn_acc_scale=0.5)
    pos, target = (0.0, 0.0, 0.0), (1.0, 0.0, 0.0)
    far_next, near_next = (7.0, 0.0, 0.0), (1.2, 0.0, 0.0)
    through = xy_speed_from_waypoints(pos, target, far_next, accept_radius_m=0.3, **kw)
    stop = xy_speed_from_waypoints(pos, target, near_next, accept_radius_m=0.3, **kw)
    assert stop == pytest.approx(max_speed_from_distance(4.0, 3.0, 1.0, 0.0))
    assert through > stop


@settings(max_examples=60, deadline=None)
@given(v0=st.floats(-4, 4), a0=st.floats(-2.5, 2.5), vt=st.floats(-5, 5))
def test_axis_smoother_respects_limits_and_reaches_target(v0, a0, vt):
    ax = AxisSmoother(0.0, v0, a0)
    ax.max_jerk, ax.max_accel, ax.max_vel = 4.0, 3.0, 5.0
    dt = 0.01
    prev_a = ax.a
    for _ in range(1500):
        ax.plan(vt)
        ax.advance(dt)
        assert abs(ax.a) <= max(3.0, abs(a0)) + 1e-6
        assert abs(ax.a - prev_a) <= 4.0 * dt + 1e-6  # jerk limit
        prev_a = ax.a
    assert ax.v == pytest.approx(vt, abs=1e-3) and ax.a == pytest.approx(0.0, abs=1e-3)


def test_position_smoother_stops_on_a_single_target_without_overshoot_at_rest_start():
    sm = PositionSmoother()
    sm.set_limits(jerk_m_s3=4.0, acc_xy_m_s2=3.0, vel_xy_m_s=12.0, acc_z_m_s2=3.0, vel_z_m_s=1.5)
    sm.cruise_speed_m_s = 5.0
    target = (10.0, 0.0, 0.0)
    for _ in range(3000):
        v = sm.velocity_target(target, target, target, True)
        sm.update(sm.pos, v, 0.01)
    assert sm.pos[0] == pytest.approx(10.0, abs=0.01)
    assert max(abs(c) for c in sm.vel) < 1e-3
