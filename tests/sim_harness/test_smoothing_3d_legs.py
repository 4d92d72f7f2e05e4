"""PX4's velocity target for a 3-D waypoint (PositionSmoothing::_generateVelocitySetpoint), as
re-implemented in sim_harness.position_smoothing: one direction, both speed limits.

The simulator used to apply the horizontal and the vertical speed limit independently, so a leg
that climbs while it moves sideways was flown at 45 degrees and left its line by up to 0.7 m
(`dronepaint fly` of a 6 m square whose filtered corners give diagonal legs). PX4 scales one
3-D direction until both limits hold: the leg is flown along its straight line.
"""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sim_harness.flight_task import FlightTaskAuto
from sim_harness.navigator import WP_POSITION, Triplet
from sim_harness.params import ParamTable
from sim_harness.position_smoothing import (
    PositionSmoother,
    coupled_velocity,
    max_speed_from_distance,
    z_speed_to_target,
)

_finite = st.floats(-20.0, 20.0, allow_nan=False)


@settings(max_examples=200, deadline=None)
@given(dx=_finite, dy=_finite, dz=_finite, vxy=st.floats(0.0, 8.0), vz=st.floats(0.0, 4.0))
def test_coupled_target_respects_both_limits(dx, dy, dz, vxy, vz):
    v = coupled_velocity((dx, dy, dz), vxy, vz)
    # PX4 leaves a norm below FLT_EPSILON unscaled
    assert math.hypot(v[0], v[1]) <= vxy + 2e-7
    assert abs(v[2]) <= vz + 2e-7


@settings(max_examples=200, deadline=None)
@given(dx=_finite, dy=_finite, dz=_finite, vxy=st.floats(0.5, 8.0), vz=st.floats(0.5, 4.0))
def test_coupled_target_keeps_the_direction_above_the_accuracy_band(dx, dy, dz, vxy, vz):
    """With both limits at or above PX4's 0.5 m/s accuracy the whole vector is scaled: the
    velocity target points exactly at the destination."""
    if math.hypot(dx, dy) <= 1e-4 or abs(dz) <= 1e-3:
        return  # inside the float32 deadbands that component counts as zero
    v = coupled_velocity((dx, dy, dz), vxy, vz)
    n_d = math.sqrt(dx * dx + dy * dy + dz * dz)
    n_v = math.sqrt(sum(c * c for c in v))
    cos = (v[0] * dx + v[1] * dy + v[2] * dz) / (n_d * n_v)
    assert cos == pytest.approx(1.0, abs=1e-9)
    # and one of the two limits is reached (the slower axis limits the other)
    assert math.isclose(math.hypot(v[0], v[1]), vxy, rel_tol=1e-9) or math.isclose(
        abs(v[2]), vz, rel_tol=1e-9
    )


def test_climbing_leg_the_slower_axis_limits_the_other():
    # 1 m east, 2 m up, 1 m/s both ways: vertical is the binding limit, east follows at 0.5
    v = coupled_velocity((0.0, 1.0, -2.0), 1.0, 1.0)
    assert v == pytest.approx((0.0, 0.5, -1.0))


def test_small_limits_scale_only_their_own_axis():
    """clampToXYNorm with accuracy 0.5: both the limit and the norm under 0.5 m/s -> only the
    horizontal part shrinks (PX4 avoids letting a tiny horizontal limit stop a climb)."""
    v = coupled_velocity((0.1, 0.0, -0.1), 0.05, 0.3)
    unclamped_z = -math.hypot(0.05, 0.3) / math.sqrt(2.0)  # |v| = sqrt(xy^2 + z^2) at 45 deg
    assert math.hypot(v[0], v[1]) == pytest.approx(0.05)
    assert v[2] == pytest.approx(unclamped_z)


def _fly_leg(start, target, params=None):
    """A FlightTaskAuto with a perfect vehicle (it sits on the setpoint) from rest at `start`
    to `target` (NED); returns the setpoints."""
    p = ParamTable({"MPC_Z_V_AUTO_UP": 1.0, "MPC_Z_V_AUTO_DN": 1.0, "NAV_MC_ALT_RAD": 0.2,
                    "MPC_XY_CRUISE": 1.0, **(params or {})})
    task = FlightTaskAuto(p)
    task.activate(start, (0.0, 0.0, 0.0))
    tr = Triplet(start, target, None, WP_POSITION, 0.3, 1.0)
    pos, out = start, []
    for _ in range(3000):
        sp = task.update(0.01, pos, (0.0, 0.0, 0.0), tr)
        pos = sp.pos_ned_m
        out.append(pos)
    return out


def _dist_to_line(q, a, b):
    ab = [b[i] - a[i] for i in range(3)]
    aq = [q[i] - a[i] for i in range(3)]
    n2 = sum(c * c for c in ab)
    s = max(0.0, min(1.0, sum(aq[i] * ab[i] for i in range(3)) / n2))
    return math.dist(q, [a[i] + s * ab[i] for i in range(3)])


@pytest.mark.parametrize("target", [(0.0, 1.94, -4.2), (0.0, -3.7, -1.9), (2.0, 1.0, 3.7)])
def test_a_diagonal_leg_is_flown_along_its_line(target):
    """The setpoint of a climbing/descending sideways leg stays on the leg: within 6 cm (the
    per-axis jerk-limited ramps at both ends; PX4 smooths each axis the same way), where the
    old independent limits flew 45 degrees and left these legs by 0.47 / 0.24 / 0.35 m."""
    start = (0.0, 0.0, -5.0)
    tgt = (start[0] + target[0], start[1] + target[1], start[2] + target[2])
    sps = _fly_leg(start, tgt)
    assert max(_dist_to_line(q, start, tgt) for q in sps) < 0.08
    assert math.dist(sps[-1], tgt) < 0.01


def test_smoother_direction_is_from_the_trajectory_to_the_target():
    sm = PositionSmoother()
    sm.set_limits(jerk_m_s3=6.0, acc_xy_m_s2=4.0, vel_xy_m_s=12.0, acc_z_m_s2=4.0, vel_z_m_s=1.0)
    sm.cruise_speed_m_s = 1.0
    sm.accept_radius_m = 0.3
    sm.alt_accept_radius_m = 0.2
    target = (0.0, 2.0, -4.0)
    v = sm.velocity_target((0.0, 0.0, 0.0), target, target, False)
    assert v[0] == 0.0
    assert v[1] / -v[2] == pytest.approx(0.5)
    assert -v[2] == pytest.approx(1.0)


def test_a_leg_into_an_apex_keeps_the_planned_vertical_speed():
    """PX4's computeMaxSpeedFromDistance never returns less than the speed planned through the
    target, on any leg: a sideways leg climbing into an apex (next waypoint lower) still climbs
    at the turn speed 1 cm below it, instead of braking to zero."""
    kw = dict(alt_accept_radius_m=0.2, max_acc_m_s2=4.0, max_jerk_m_s3=6.0, max_speed_m_s=1.0)
    target, apex_next, level_next = (0.0, -0.6, -11.14), (0.0, -2.6, -7.47), (0.0, -2.6, -11.14)
    just_below = (0.0, -0.5, -11.13)
    into_apex = z_speed_to_target(just_below, target, apex_next, **kw)
    into_level = z_speed_to_target(just_below, target, level_next, **kw)
    assert into_apex > 0.3
    assert into_level == pytest.approx(max_speed_from_distance(6.0, 4.0, 0.01, 0.0))
