"""The planner's PX4 timing model (mission.px4_tuning) against real PX4 SITL flights.

The recorded flights in ../shared/data/px4_sitl (PX4 main 2026-03, SIH quadrotor, the square
of its README) carry PX4's own mission progress: the time MISSION_CURRENT moved on to each item.
The stroke time is from the first stroke item becoming current (the vehicle leaves the first
corner after its hold) to the mission finishing (the last waypoint accepted). Nothing of the
planner is used to get those figures. On real PX4 SITL with the painting parameters the px4
tier checks the same model (tests/px4/test_px4_single.py, `mission_timing`).
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from mission import px4_tuning as pt
from mission.waypoints import WaypointPlan

#: measured on PX4 from its mission progress (see module doc); within the model's domain
IN_DOMAIN = ("rtk_M_corners_a0.3_v1_zv1_altrad0.2", "rtk_M_sparse1_a0.3_v1_zv1_altrad0.2",
             "rtk_M_sparse1_a0.3_v1")


def _setup(shared_data, name: str) -> dict:
    return json.loads((shared_data / "px4_sitl" / f"{name}.json").read_text())


def _waypoints(setup: dict) -> WaypointPlan:
    """The flight's waypoints as the planner would hold them: ENU from home, corners where
    the path turns more than 30°, the measured window starting after the first hold."""
    enu = np.array(setup["waypoints"], dtype=float)[:, [1, 0, 2]]
    u = np.diff(enu, axis=0)
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    corner = np.ones(len(enu), dtype=bool)
    corner[1:-1] = (u[:-1] * u[1:]).sum(axis=1) < np.cos(np.radians(30.0))
    k = len(enu)
    return WaypointPlan(np.arange(k), enu, np.full(k - 1, float(setup["speed"])),
                        np.ones(k - 1, dtype=bool), corner, np.zeros(k), 0.0)


def _params(setup: dict) -> dict[str, float]:
    return {k: float(v) for k, v in setup["params"].items() if k in pt.PX4_DEFAULTS}


def _progress_times(setup: dict) -> np.ndarray:
    """When each stroke waypoint was accepted (s from leaving the first one), from PX4's
    mission progress: item seq s+1 current = waypoint s (seq 0 is DO_CHANGE_SPEED) reached."""
    first = setup["first_stroke_seq"]
    t = {seq: ts for ts, seq, _ in setup["progress"]}
    t0 = t[first]
    return np.array([t[s] - t0 for s in range(first, max(t) + 1)])


@pytest.mark.parametrize("name", IN_DOMAIN)
def test_stroke_time_matches_px4_progress(shared_data, name):
    s = _setup(shared_data, name)
    measured = _progress_times(s)[-1]
    planned = pt.px4_stroke_time_s(_waypoints(s), _params(s), float(s["acc"]))
    assert planned == pytest.approx(measured, rel=0.06), (name, planned, measured)


def test_corner_runs_match_px4_run_by_run(shared_data):
    """Each side of the corner-waypoint square: from leaving a corner to accepting the next."""
    s = _setup(shared_data, "rtk_M_corners_a0.3_v1_zv1_altrad0.2")
    wp = _waypoints(s)
    runs_px4 = np.diff(_progress_times(s))
    planned = pt.px4_waypoint_times_s(wp, _params(s), float(s["acc"]))
    assert np.abs(np.diff(planned) - runs_px4).max() <= 0.6, (np.diff(planned), runs_px4)


def test_waypoints_one_metre_apart_pass_at_the_measured_speed(shared_data):
    """The horizontal 1 m legs between the corners, flown through: PX4's mean speed on them
    (its progress) against the model's pass speed with PX4's defaults (a 3, j 4)."""
    s = _setup(shared_data, "rtk_M_sparse1_a0.3_v1_zv1_altrad0.2")
    wp = _waypoints(s)
    t = _progress_times(s)
    legs = np.diff(t)
    h = np.linalg.norm(np.diff(wp.pos_enu_m[:, :2], axis=0), axis=1)
    flowing = (h > 0.9) & ~wp.corner[1:] & ~wp.corner[:-1]  # neither end a corner
    measured = float((h[flowing] / legs[flowing]).mean())
    model = float(pt.pass_speed_m_s(1.0, 3.0, 4.0))
    assert model == pytest.approx(measured, rel=0.08), (model, measured)


def test_dense_waypoints_are_outside_the_model(shared_data):
    """0.25 m apart, closer than the 0.3 m acceptance radius: PX4 flew it in 62 s, the model
    says far more — the planner never emits such waypoints (mission.waypoints keeps them at
    least one acceptance radius apart), so the model is not used there."""
    s = _setup(shared_data, "rtk_M_dense_a0.3_v1")
    wp = _waypoints(s)
    spacing = np.linalg.norm(np.diff(wp.pos_enu_m, axis=0), axis=1)
    assert spacing.max() < float(s["acc"])
    t = {seq: ts for ts, seq, _ in s["progress"]}
    measured = t[max(t)] - t[s["first_stroke_seq"]]
    assert 55.0 < measured < 65.0
    assert pt.px4_stroke_time_s(wp, _params(s), float(s["acc"])) > 1.2 * measured
