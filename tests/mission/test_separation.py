"""The separation check: continuous between samples, conservative off the grid, typed errors."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mission.errors import MissionFileError, PlanError, SeparationError
from mission.indoor import check_indoor
from mission.model import Trajectory
from mission.obstacle_files import load_obstacles
from mission.obstacles import Box, GeofenceWalls, Ground, Sphere, VerticalCylinder
from mission.resample import resample_equidistant
from mission.separation import (
    INDOOR_MIN_SEPARATION_M,
    OUTDOOR_MIN_SEPARATION_M,
    check_separation,
    resample_on_grid,
)
from mission.swarm import SwarmConfig, plan_swarm
from mission.timing import time_path


def _tr(t, p) -> Trajectory:
    return Trajectory(np.asarray(t, float), np.asarray(p, float), np.ones(len(t), bool))


def _fine_min(trajs, dt=1e-3):
    t = np.arange(min(x.t_s[0] for x in trajs), max(x.t_s[-1] for x in trajs) + dt, dt)
    pos = [np.column_stack([np.interp(t, x.t_s, x.pos_enu_m[:, d]) for d in range(3)])
           for x in trajs]
    best = np.inf
    for i in range(len(pos)):
        for j in range(i + 1, len(pos)):
            best = min(best, float(np.linalg.norm(pos[i] - pos[j], axis=1).min()))
    return best


def _side_by_side(gap_m: float) -> list[Trajectory]:
    """Two Crazyflies flying 2 m along x at 1 m height, `gap_m` apart in y, timed from rest."""
    out = []
    for y in (-gap_m / 2, gap_m / 2):
        p, _ = resample_equidistant(np.array([[-1.0, y, 1.0], [1.0, y, 1.0]]), 0.05)
        out.append(Trajectory(time_path(p, 0.5, 1.0), p, np.ones(len(p), bool)))
    return out


def test_the_documented_minimums_are_what_the_default_checks_hold():
    """0.3 m indoors (the default of `check_indoor`), 1.5 m outdoors (of `plan_swarm`), as the
    module doc and README say: judged by what the checks accept and refuse."""
    assert 0.3 <= check_indoor(_side_by_side(0.31))["min_separation_m"] <= 0.31  # a lower bound
    with pytest.raises(SeparationError) as e:
        check_indoor(_side_by_side(0.29))
    assert e.value.limit == INDOOR_MIN_SEPARATION_M == 0.3
    # a head-on swap outdoors: the default plan keeps them 1.5 m apart (measured here at 1 ms)
    a = _tr([0, 20], [[-15, 0, 10], [15, 0, 10]])
    b = _tr([0, 20], [[15, 0, 10], [-15, 0, 10]])
    plan = plan_swarm([a, b], 2, cfg=SwarmConfig(share="split"))
    assert plan.min_separation_limit_m == OUTDOOR_MIN_SEPARATION_M == 1.5
    assert _fine_min(plan.trajectories) >= 1.5 - 1e-6


def test_a_crossing_between_samples_is_caught():
    # sampled once per second, the two drones are never closer than ~7 m at a sample, but they
    # pass through the same point at t = 0.5 s
    a = _tr([0, 1], [[-5, 0, 10], [5, 0, 10]])
    b = _tr([0, 1], [[0, -5, 10], [0, 5, 10]])
    with pytest.raises(SeparationError) as e:
        check_separation([a, b], 1.5, dt_s=1.0)
    assert e.value.value == pytest.approx(0.0, abs=1e-9)
    assert e.value.t_s == pytest.approx(0.5)
    assert "vehicles 1 and 2" in str(e.value) and e.value.limit == 1.5


def test_names_the_given_vehicle_ids():
    a = _tr([0, 1], [[0, 0, 10], [0, 0, 10]])
    b = _tr([0, 1], [[1, 0, 10], [1, 0, 10]])
    with pytest.raises(SeparationError, match=r"vehicles 7 and 9 come 1\.000 m apart"):
        check_separation([a, b], 1.5, vehicle_ids=[7, 9])
    r = check_separation([a, b], INDOOR_MIN_SEPARATION_M)
    assert r.min_separation_m == pytest.approx(1.0) and r.worst_pair == (1, 2)


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 100_000), n=st.integers(2, 5), dt=st.sampled_from([0.1, 0.25, 0.7]))
def test_reported_minimum_is_a_tight_lower_bound(seed, n, dt):
    """Random trajectories off the grid: the report never exceeds the true minimum (fine brute
    force) and, for on-grid samples, equals it."""
    rng = np.random.default_rng(seed)
    trajs = []
    for _ in range(n):
        k = int(rng.integers(2, 8))
        t = np.sort(rng.uniform(0, 5, k))
        t = t[np.concatenate([[True], np.diff(t) > 1e-3])]
        trajs.append(_tr(t, rng.uniform(-5, 5, (len(t), 3))))
    rep = check_separation(trajs, 0.0, dt_s=dt, raise_on_violation=False)
    truth = _fine_min(trajs)
    assert rep.min_separation_m <= truth + 1e-9
    # conservative by at most twice the two resampling gaps: |g_i - g_j| >= truth - e_i - e_j
    assert rep.min_separation_m >= truth - 4 * rep.resample_error_m - 1e-9
    on_grid = [_tr(np.arange(6) * 1.0, rng.uniform(-5, 5, (6, 3))) for _ in range(n)]
    rep = check_separation(on_grid, 0.0, dt_s=1.0, raise_on_violation=False)
    assert rep.resample_error_m == 0.0
    assert rep.min_separation_m == pytest.approx(_fine_min(on_grid), abs=2e-3)


def test_resampling_gap_is_exact_at_the_corner():
    tr = _tr([0.0, 0.5, 1.0], [[0, 0, 0], [1, 1, 0], [2, 0, 0]])
    _, e = resample_on_grid(tr, np.array([0.0, 1.0]))
    assert e == pytest.approx(1.0)  # the grid path cuts the corner by 1 m


@pytest.mark.parametrize(("obstacle", "inside", "outside", "d_out"), [
    (Sphere([0, 0, 10], 2.0), [0, 0, 11], [0, 0, 15], 3.0),
    (VerticalCylinder([0, 0], 1.0, 0.0, 20.0), [0.5, 0, 5], [0, 4, 25], np.hypot(3, 5)),
    (Box([0, 0, 0], [2, 2, 2]), [1, 1, 1], [5, 6, 1], 5.0),
    (Ground(1.0), [0, 0, 0.5], [0, 0, 4], 3.0),
    (GeofenceWalls([[0, 0], [10, 0], [10, 10], [0, 10]], 0.0, 50.0), [11, 5, 5], [5, 3, 10], 3.0),
])
def test_signed_distances(obstacle, inside, outside, d_out):
    d, n = obstacle.distance_and_normal(np.array([inside, outside], float))
    assert d[0] < 0 < d[1]
    assert d[1] == pytest.approx(d_out)
    np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0)


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 100_000))
def test_signed_distances_are_1_lipschitz_and_point_along_the_normal(seed):
    rng = np.random.default_rng(seed)
    obstacles = [Sphere([1, 2, 3], 1.5), VerticalCylinder([0, 1], 2.0, -1.0, 3.0),
                 Box([-1, -2, 0], [2, 1, 1.5]), Ground(0.5),
                 GeofenceWalls([[-4, -4], [5, -3], [4, 6], [0, 2], [-5, 5]], -3.0, 6.0)]
    p = rng.uniform(-7, 7, (200, 3))
    q = p + rng.normal(0, 0.5, p.shape)
    for ob in obstacles:
        dp, n = ob.distance_and_normal(p)
        dq, _ = ob.distance_and_normal(q)
        assert np.all(np.abs(dp - dq) <= np.linalg.norm(p - q, axis=1) + 1e-9), ob.describe()
        # a small step along the normal raises the distance by that step (away from kinks)
        ds, _ = ob.distance_and_normal(p + 1e-4 * n)
        assert np.median((ds - dp) / 1e-4) == pytest.approx(1.0, abs=1e-3), ob.describe()


def test_a_pass_through_an_obstacle_between_samples_is_caught():
    ball = Sphere([0, 0, 10], 1.0)
    tr = _tr([0, 1], [[-5, 0, 10], [5, 0, 10]])  # both samples 4 m outside the ball
    with pytest.raises(SeparationError, match="obstacle 0") as e:
        check_separation([tr], 1.5, obstacles=[ball], obstacle_clearance_m=0.5, dt_s=1.0)
    assert e.value.value == pytest.approx(-1.0, abs=2e-3)
    assert e.value.t_s == pytest.approx(0.5, abs=1e-3)
    ok = _tr([0, 1], [[-5, 2, 10], [5, 2, 10]])  # passes 1 m above the surface
    rep = check_separation([ok], 1.5, obstacles=[ball], obstacle_clearance_m=0.5, dt_s=1.0)
    assert rep.min_obstacle_clearance_m == pytest.approx(1.0, abs=2e-3)


def test_bad_input():
    with pytest.raises(PlanError, match="no trajectories"):
        check_separation([])
    with pytest.raises(PlanError, match="dt_s"):
        check_separation([_tr([0, 1], [[0, 0, 0], [1, 0, 0]])], dt_s=0)


def test_obstacle_file(tmp_path):
    doc = {"obstacles": [
        {"type": "sphere", "center_enu_m": [0, 0, 10], "radius_m": 2},
        {"type": "cylinder", "center_en_m": [5, 5], "radius_m": 1, "z_min_m": 0, "z_max_m": 30},
        {"type": "box", "min_enu_m": [0, 0, 0], "max_enu_m": [1, 1, 1]},
        {"type": "ground"},
        {"type": "geofence", "polygon_en_m": [[0, 0], [9, 0], [0, 9]], "z_min_m": 0, "z_max_m": 9},
    ]}
    p = tmp_path / "obs.json"
    p.write_text(json.dumps(doc))
    obs = load_obstacles(p)
    assert [type(o).__name__ for o in obs] == ["Sphere", "VerticalCylinder", "Box", "Ground",
                                               "GeofenceWalls"]
    bad = [
        ({"obstacle": []}, "only key 'obstacles'"),
        ({"obstacles": [{"type": "cone"}]}, r"obstacles\[0\]: unknown type 'cone'"),
        ({"obstacles": [{"type": "sphere", "radius_m": 1}]}, r"missing keys \['center_enu_m'\]"),
        ({"obstacles": [{"type": "sphere", "center_enu_m": [0, 0, 0], "radius_m": 1, "r": 2}]},
         r"unknown keys \['r'\]"),
        ({"obstacles": [{"type": "sphere", "center_enu_m": [0, 0], "radius_m": 1}]},
         "center_enu_m must be 3"),
        ({"obstacles": [{"type": "sphere", "center_enu_m": [0, 0, 0], "radius_m": -1}]},
         "radius_m"),
        ({"obstacles": [{"type": "box", "min_enu_m": [0, 0, 0], "max_enu_m": [0, 1, 1]}]},
         "min_enu_m < max_enu_m"),
        ({"obstacles": [{"type": "sphere", "center_enu_m": "x", "radius_m": 1}]},
         "center_enu_m: expected a number or a list"),
    ]
    for doc, what in bad:
        p.write_text(json.dumps(doc))
        with pytest.raises(MissionFileError, match=what):
            load_obstacles(p)


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 100_000), n=st.integers(2, 60))
def test_k_d_tree_pruning_finds_the_same_minimum_as_all_pairs(seed, n):
    """The grid check's candidate pruning (nearest midpoints + longest step) loses no pair: its
    minimum equals the all-pairs closest approach over every step, exactly."""
    from mission.separation import check_separation_grid

    rng = np.random.default_rng(seed)
    steps = 12
    pos = np.cumsum(rng.normal(0, float(rng.uniform(0.1, 3.0)), (steps, n, 3)), axis=0)
    pos += rng.uniform(-20, 20, (1, n, 3))
    t = np.arange(steps) * 0.1
    rep = check_separation_grid(t, lambda k: pos[k], n, 0.0, raise_on_violation=False)
    best = np.inf
    for k in range(steps - 1):
        for i in range(n):
            for j in range(i + 1, n):
                r0 = pos[k, i] - pos[k, j]
                w = pos[k + 1, i] - pos[k + 1, j] - r0
                s = np.clip(-(r0 @ w) / (w @ w), 0, 1) if w @ w > 0 else 0.0
                best = min(best, float(np.linalg.norm(r0 + s * w)))
    assert rep.min_separation_m == pytest.approx(best, rel=1e-12, abs=1e-12)
