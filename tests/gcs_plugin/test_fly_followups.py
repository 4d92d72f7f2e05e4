"""`dronepaint fly` follow-ups: offboard drag default, honest planned time, separation re-check."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from gcs_plugin.cli.main import build_parser
from gcs_plugin.swarm.fly_offboard import transit_schedule
from gcs_plugin.swarm.fly_options import FlyOptions


def test_drag_feed_forward_defaults_to_one_on_cli_and_options():
    args = build_parser().parse_args(["fly", "plans", "--ports", "15000"])
    assert args.drag == 1.0
    assert FlyOptions().drag_coeff == 1.0
    assert build_parser().parse_args(["fly", "p", "--ports", "1", "--drag", "0"]).drag == 0.0


def test_transit_schedule_carries_the_drag_feed_forward():
    start, first = (0.0, 0.0, 5.0), (4.0, 0.0, 5.0)
    with_drag = transit_schedule(start, first, FlyOptions(drag_coeff=1.0))
    plain = transit_schedule(start, first, dataclasses.replace(FlyOptions(), drag_coeff=0.0))
    np.testing.assert_allclose(with_drag.pos_enu_m, plain.pos_enu_m)
    np.testing.assert_allclose(with_drag.vel_enu_m_s, plain.vel_enu_m_s)
    extra = with_drag.acc_enu_m_s2 - plain.acc_enu_m_s2
    # acc += drag * velocity 0.25 s ahead (mission.setpoints' lead): ~1 m/s^2 east at cruise
    cruise = np.abs(plain.vel_enu_m_s[:, 0] - 1.0) < 1e-6
    assert cruise.sum() > 10
    # (the lead sees the braking 0.25 s early: less at the cruise's end)
    assert np.median(extra[cruise, 0]) == pytest.approx(1.0, abs=1e-6)
    assert extra[:, 0].min() >= -1e-9
    assert np.abs(extra[:, 1:]).max() < 1e-9
    assert plain.pos_enu_m[0] == pytest.approx(start) and plain.pos_enu_m[-1] == pytest.approx(
        first)


# ----------------------------------------------------------------- honest time vs plan (issue 9)
def _square_items(hold_s: float = 0.0, midpoint: bool = False):
    from mission.model import GeoPoint
    from tests.gcs_plugin.sim_helpers import waypoint_items

    home = GeoPoint(47.397742, 8.545594, 488.0)
    pts = [(0, 0, 5), (6, 0, 5), (6, 0, 11), (0, 0, 11), (0, 0, 5)]
    if midpoint:
        pts.insert(1, (3, 0, 5))
    items = waypoint_items(home, pts, speed_m_s=1.0, acceptance_m=0.3)
    if hold_s:
        items = [dataclasses.replace(it, param1=hold_s) if it.seq == 2 else it for it in items]
    return home, items


def _vehicle(home, items, params):
    from gcs_plugin.swarm.fly_options import VehiclePlan
    from gcs_plugin.swarm.fly_run import FlyVehicle
    from mission.mission_paths import path_from_items

    v = FlyVehicle(VehiclePlan(1, tuple(items), home, 1.0), link=None, origin=home,
                   path_enu_m=path_from_items(items, home, home))
    v.stroke_params = params
    return v


def test_waypoint_times_end_at_the_px4_stroke_time_and_share_runs_by_length():
    from mission.mission_paths import acceptance_radius_m, waypoint_plan_from_items
    from mission.px4_tuning import px4_params_for, px4_stroke_time_s, px4_waypoint_times_s

    home, items = _square_items(midpoint=True)
    wp = waypoint_plan_from_items(items, home, home, 1.0)
    params = px4_params_for(wp)
    assert acceptance_radius_m(items) == pytest.approx(0.3)
    t = px4_waypoint_times_s(wp, params, 0.3)
    assert t[0] == 0.0 and np.all(np.diff(t) > 0)
    assert t[-1] == pytest.approx(px4_stroke_time_s(wp, params, 0.3))
    assert t[1] == pytest.approx(t[2] / 2, rel=0.01)  # the first side's midpoint: flown through
    assert t[-1] > 24.0 * 1.05  # length / speed ignores the four stops


def test_planned_duration_is_px4_time_with_the_stroke_params_and_holds():
    from gcs_plugin.swarm.fly_report import nominal_duration_s, planned_duration_s
    from mission.mission_paths import waypoint_plan_from_items
    from mission.px4_tuning import px4_params_for

    home, items = _square_items()
    wp = waypoint_plan_from_items(items, home, home, 1.0)
    tuned = _vehicle(home, items, px4_params_for(wp))
    untuned = _vehicle(home, items, {})
    assert nominal_duration_s(tuned) == pytest.approx(24.0, rel=1e-3)
    assert planned_duration_s(tuned) > 24.0 * 1.05
    # untuned, PX4 flies the vertical sides at its defaults (3 m/s up, 1.5 down): less time
    assert planned_duration_s(untuned) < planned_duration_s(tuned) - 2.0
    home, held = _square_items(hold_s=2.0)
    held_v = _vehicle(home, held, tuned.stroke_params)
    assert nominal_duration_s(held_v) == pytest.approx(26.0, rel=1e-3)
    assert planned_duration_s(held_v) == pytest.approx(planned_duration_s(tuned) + 2.0,
                                                       abs=0.05)
    tuned.schedule_s = 31.5  # offboard: the streamed schedule is the plan
    assert planned_duration_s(tuned) == 31.5
