"""Issue 9's targets: the planner's output flown through the PX4-calibrated simulator.

Vertical 6 m square at 1 m/s (the recorded PX4 flights' stroke), RTK-level estimate noise, in
virtual time. Mission: ≤ 6 cm mean, ≤ 20 cm max, stroke within 25 % of the planned time;
offboard: ≤ 4 cm mean, ≤ 15 cm max. Errors as /work/shared/data/px4_sitl/README.md.
"""

import numpy as np
import pytest

from mission.model import Trajectory
from mission.px4_tuning import px4_params_for, px4_stroke_time_s
from mission.setpoints import offboard_setpoints
from mission.waypoints import choose_waypoints
from sim_harness.params import PX4_PARAMS
from tests.geometry_oracle import distance_to_polyline
from tests.sim_harness import fidelity as fid

SPEED = 1.0
SIDE_M = 6.0


def _enu_to_ned(p):
    p = np.asarray(p, dtype=float)
    return np.stack([p[:, 1], p[:, 0], -p[:, 2]], axis=1)


def _timed(pts, speed):
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
    return s / speed


def _square(speed=SPEED):
    pts = fid.densify(np.array([(e, 10.0, u) for e, u in fid.SQUARE_EU_M]), 0.05)
    return Trajectory(t_s=_timed(pts, speed), pos_enu_m=pts, light_on=np.ones(len(pts), bool))


def _from_hover(speed=SPEED, hold_s=1.5):
    """What the ground station streams: take-off point -> first corner (pen up), a hold there,
    then the square (pen down)."""
    sq = _square(speed)
    tr = fid.densify(np.array([(0.0, 0.0, 8.0), sq.pos_enu_m[0]]), 0.05)
    t_tr = _timed(tr, speed)
    t0 = t_tr[-1] + hold_s
    return Trajectory(
        t_s=np.concatenate([t_tr, [t0], t0 + sq.t_s[1:]]),
        pos_enu_m=np.vstack([tr, tr[-1:], sq.pos_enu_m[1:]]),
        light_on=np.concatenate([np.zeros(len(tr) + 1, bool), np.ones(len(sq) - 1, bool)]),
    )


def _fly_mission(params_filter=None, seed=7):
    wp = choose_waypoints(_square(), acceptance_radius_m=0.3)
    params = px4_params_for(wp)
    if params_filter is not None:
        params = {k: v for k, v in params.items() if k in params_filter}
    res = fid.fly_mission(_enu_to_ned(wp.pos_enu_m), speed_m_s=SPEED, accept_m=0.3,
                          params={k: v for k, v in params.items() if k in PX4_PARAMS},
                          seed=seed)
    return res, px4_stroke_time_s(wp, params)


def _fly_offboard(traj, seed=7, **kw):
    sch = offboard_setpoints(traj, **kw)
    r = fid.fly_schedule(sch.t_s, _enu_to_ned(sch.pos_enu_m), _enu_to_ned(sch.vel_enu_m_s),
                         _enu_to_ned(sch.acc_enu_m_s2), corners_ned=fid.square_ned(),
                         transit_speed_m_s=SPEED, seed=seed)
    t_start = float(r.t_s[0])
    lit = np.flatnonzero(sch.light_on)
    m = (r.t_s >= t_start + sch.t_s[lit[0]]) & (r.t_s <= t_start + sch.t_s[-1])
    d = distance_to_polyline(r.pos_ned_m[m], fid.square_ned())
    return float(d.mean()), float(d.max())


@pytest.mark.parametrize("seed", [7, 3])
def test_mission_mode_meets_the_targets_at_1_m_s(seed):
    res, planned_s = _fly_mission(seed=seed)
    assert res.mean_err_m <= 0.06, res.mean_err_m
    assert res.max_err_m <= 0.20, res.max_err_m
    # honest: against the time PX4 needs (stops at the corners) and against length / speed
    assert abs(res.stroke_time_s / planned_s - 1.0) <= 0.25, (res.stroke_time_s, planned_s)
    assert res.stroke_time_s <= 1.25 * 4 * SIDE_M / SPEED, res.stroke_time_s


def test_the_recorded_parameters_alone_miss_the_mission_target():
    """The check above can fail: Z speeds + NAV_MC_ALT_RAD alone (the measured 9/21 cm setup)
    fly ~10 cm mean and 1.33x the length/speed time on the same simulator."""
    res, _ = _fly_mission({"MPC_Z_V_AUTO_UP", "MPC_Z_V_AUTO_DN", "NAV_MC_ALT_RAD"})
    assert res.mean_err_m > 0.06
    assert res.stroke_time_s > 1.25 * 4 * SIDE_M / SPEED


def test_px4_stroke_time_tracks_the_simulated_vehicle():
    res, planned_s = _fly_mission()
    naive_s = 4 * SIDE_M / SPEED
    # closer to what the vehicle really takes than length / speed is
    assert abs(res.stroke_time_s - planned_s) < abs(res.stroke_time_s - naive_s)


def test_px4_stroke_time_of_a_curve_with_flowing_waypoints():
    """A horizontal 2 m circle at 1 m/s: PX4 caps the speed at every waypoint so that it could
    stop at the next one (~0.7 m/s here); the estimate knows it, length / speed does not."""
    th = np.linspace(0, 2 * np.pi, 1200)
    pts = np.column_stack([2 * np.cos(th), 10 + 2 * np.sin(th), np.full_like(th, 10.0)])
    traj = Trajectory(t_s=_timed(pts, SPEED), pos_enu_m=pts, light_on=np.ones(len(pts), bool))
    wp = choose_waypoints(traj, acceptance_radius_m=0.3)
    params = px4_params_for(wp)
    res = fid.fly_mission(_enu_to_ned(wp.pos_enu_m), speed_m_s=SPEED, accept_m=0.3,
                          params={k: v for k, v in params.items() if k in PX4_PARAMS})
    planned = px4_stroke_time_s(wp, params)
    assert abs(res.stroke_time_s / planned - 1.0) <= 0.15, (res.stroke_time_s, planned)
    assert res.stroke_time_s > 1.3 * traj.duration_s


@pytest.mark.parametrize("seed", [7, 3])
def test_offboard_mode_meets_the_targets_at_1_m_s(seed):
    mean, mx = _fly_offboard(_from_hover(), seed=seed, rate_hz=20.0, max_acc_m_s2=2.0,
                             drag_coeff=1.0)
    assert mean <= 0.04, mean
    assert mx <= 0.15, mx


def test_drag_lead_reduces_corner_overshoot_at_2_m_s():
    traj = _from_hover(speed=2.0)
    _, max_lead = _fly_offboard(traj, rate_hz=20.0, max_acc_m_s2=2.0, drag_coeff=1.0)
    _, max_now = _fly_offboard(traj, rate_hz=20.0, max_acc_m_s2=2.0, drag_coeff=1.0,
                               drag_lead_s=0.0)
    assert max_lead < 0.8 * max_now, (max_lead, max_now)
