"""Potential-field deconfliction: conflicts resolved, strokes kept elsewhere, obstacles kept out.

Every result is re-checked here by brute force (all pairs, finely sampled in time), not only by
the planner's own verification.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mission.deconflict import DeconflictConfig, deconflict, dense_pairs, kdtree_pairs
from mission.errors import PlanError, SeparationError
from mission.model import Trajectory
from mission.obstacles import Box, Ground, Sphere, VerticalCylinder
from mission.swarm import SwarmConfig, plan_swarm


def _timed(p: np.ndarray, speed: float) -> Trajectory:
    t = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1) / speed)])
    return Trajectory(t, p, np.ones(len(p), bool))


def _line(a, b, speed=2.0, n=41) -> Trajectory:
    a, b = np.asarray(a, float), np.asarray(b, float)
    return _timed(a + np.linspace(0, 1, n)[:, None] * (b - a), speed)


def _brute_min_separation(trajs, dt=0.01) -> float:
    t0 = min(tr.t_s[0] for tr in trajs)
    t1 = max(tr.t_s[-1] for tr in trajs)
    t = np.arange(t0, t1 + dt, dt)
    pos = np.stack([np.column_stack([np.interp(t, tr.t_s, tr.pos_enu_m[:, d]) for d in range(3)])
                    for tr in trajs], axis=1)
    diff = pos[:, :, None, :] - pos[:, None, :, :]
    d = np.linalg.norm(diff, axis=3)
    n = len(trajs)
    d[:, np.arange(n), np.arange(n)] = np.inf
    return float(d.min())


def _brute_clearance(trajs, obstacle, dt=0.01) -> float:
    out = np.inf
    for tr in trajs:
        t = np.arange(tr.t_s[0], tr.t_s[-1] + dt, dt)
        p = np.column_stack([np.interp(t, tr.t_s, tr.pos_enu_m[:, d]) for d in range(3)])
        out = min(out, float(obstacle.distance_and_normal(p)[0].min()))
    return out


def test_head_on_swap_keeps_the_minimum():
    a = _line([-15, 0, 10], [15, 0, 10])
    b = _line([15, 0, 10], [-15, 0, 10])
    assert _brute_min_separation([a, b]) < 0.1  # the references collide
    plan = plan_swarm([a, b], 2, cfg=SwarmConfig(share="split", min_separation_m=1.5))
    # split of two strokes over two drones: each keeps its own stroke
    assert plan.min_separation_m >= 1.5
    assert _brute_min_separation(plan.trajectories) >= 1.5 - 1e-6
    assert all(d > 0.3 for d in plan.max_deviation_m)  # both gave way (keep right)
    # after the encounter both are back on their stroke exactly
    for tr, ref in zip(plan.trajectories, plan.references, strict=True):
        np.testing.assert_array_equal(tr.pos_enu_m[-1], ref.pos_enu_m[-1])


def test_vertical_head_on_is_resolved_by_the_seeded_escape():
    # exactly aligned on the vertical axis: the keep-right turn gives no direction there
    a = _line([0, 0, 5], [0, 0, 25], speed=1.5)
    b = _line([0, 0, 25], [0, 0, 5], speed=1.5)
    plan = plan_swarm([a, b], 2, cfg=SwarmConfig(share="split", seed=3))
    assert _brute_min_separation(plan.trajectories) >= 1.5 - 1e-6


def test_four_way_crossing_at_the_centre():
    ends = [([-12, 0, 10], [12, 0, 10]), ([12, 0, 10], [-12, 0, 10]),
            ([0, -12, 10], [0, 12, 10]), ([0, 12, 10], [0, -12, 10])]
    trajs = [_line(a, b) for a, b in ends]
    plan = plan_swarm(trajs, 4, cfg=SwarmConfig(share="split"))
    assert _brute_min_separation(plan.trajectories) >= 1.5 - 1e-6


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 10_000))
def test_a_lone_drone_flies_its_stroke_unchanged(seed):
    rng = np.random.default_rng(seed)
    p = np.cumsum(rng.uniform(-2, 2, (30, 3)), axis=0) + np.array([0, 0, 20])
    tr = _timed(p, speed=float(rng.uniform(0.5, 4.0)))
    plan = plan_swarm([tr], 1, cfg=SwarmConfig(share="copy"))
    out = plan.trajectories[0]
    np.testing.assert_array_equal(out.t_s, tr.t_s)
    assert np.abs(out.pos_enu_m - tr.pos_enu_m).max() <= 1e-3
    assert plan.max_deviation_m == (0.0,)


def test_drones_without_conflict_are_not_touched_even_in_a_crowd():
    # a line formation copying a square; far from each other → every stroke exact
    sq = np.array([[0, 0, 10], [4, 0, 10], [4, 0, 14], [0, 0, 14], [0, 0, 10]], float)
    tr = _timed(np.vstack([np.linspace(sq[i], sq[i + 1], 9)[:-1] for i in range(4)] + [sq[-1:]]),
                speed=1.0)
    plan = plan_swarm([tr], 6, cfg=SwarmConfig(formation="line", spacing_m=6.0))
    for out, ref in zip(plan.trajectories, plan.references, strict=True):
        assert out is ref
    assert max(plan.max_deviation_m) == 0.0


def test_the_k_d_tree_and_the_naive_search_give_the_same_plan():
    rng = np.random.default_rng(7)
    n, steps = 30, 80
    start = rng.uniform(-10, 10, (n, 3))
    goal = rng.uniform(-10, 10, (n, 3))
    t = np.arange(steps) * 0.1
    ref = start[None] + (t / t[-1])[:, None, None] * (goal - start)[None]
    x = ref[0]
    for radius in (0.5, 3.0, 40.0):
        a = {tuple(p) for p in kdtree_pairs(x, radius)}
        b = {tuple(p) for p in dense_pairs(x, radius)}
        assert a == b
    cfg = DeconflictConfig()
    d1 = deconflict(t, lambda k: ref[k], n, cfg, pairs_fn=kdtree_pairs)
    d2 = deconflict(t, lambda k: ref[k], n, cfg, pairs_fn=dense_pairs)
    np.testing.assert_allclose(d1.dense(), d2.dense(), atol=1e-9)
    assert d1.deviated_samples > 0


def test_same_seed_same_plan():
    a = _line([0, 0, 5], [0, 0, 25], speed=1.5)
    b = _line([0, 0, 25], [0, 0, 5], speed=1.5)
    p1 = plan_swarm([a, b], 2, cfg=SwarmConfig(share="split", seed=11))
    p2 = plan_swarm([a, b], 2, cfg=SwarmConfig(share="split", seed=11))
    for x, y in zip(p1.trajectories, p2.trajectories, strict=True):
        np.testing.assert_array_equal(x.pos_enu_m, y.pos_enu_m)


@pytest.mark.parametrize("obstacle", [
    Sphere([5, 0, 10], 1.5),
    VerticalCylinder([5, 0.2], 1.0, 0.0, 40.0),
    Box([4, -1, 8], [6, 1, 12]),
])
def test_an_obstacle_on_the_stroke_is_flown_around(obstacle):
    tr = _line([-5, 0, 10], [15, 0, 10], speed=1.5)
    assert _brute_clearance([tr], obstacle) < 0
    plan = plan_swarm([tr], 1, cfg=SwarmConfig(obstacles=(obstacle,), obstacle_clearance_m=0.75))
    assert _brute_clearance(plan.trajectories, obstacle) >= 0.75 - 1e-3
    np.testing.assert_allclose(plan.trajectories[0].pos_enu_m[-1], [15, 0, 10], atol=1e-3)


def test_the_ground_pushes_up():
    tr = _timed(np.array([[0, 0, 5], [5, 0, 0.2], [10, 0, 5]], float), speed=1.0)
    plan = plan_swarm([tr], 1, cfg=SwarmConfig(obstacles=(Ground(0.0),), obstacle_clearance_m=1.0))
    assert _brute_clearance(plan.trajectories, Ground(0.0)) >= 1.0 - 1e-3


def _scene(seed: int, n: int):
    rng = np.random.default_rng(seed)
    starts = rng.uniform(-8, 8, (n, 3)) * [1, 1, 0.3] + [0, 0, 15]
    goals = rng.uniform(-8, 8, (n, 3)) * [1, 1, 0.3] + [0, 0, 15]
    speed = rng.uniform(0.5, 3.0, n)
    trajs = [_line(a, b, speed=s, n=12) for a, b, s in zip(starts, goals, speed, strict=True)]
    centre = rng.uniform(-4, 4, 3) + np.array([0, 0, 15])
    size = float(rng.uniform(0.5, 2.0))
    kind = int(rng.integers(3))
    if kind == 0:
        ob = Sphere(centre, size)
    elif kind == 1:
        ob = VerticalCylinder(centre[:2], size, 0.0, centre[2] + size)
    else:
        ob = Box(centre - size, centre + size)
    return trajs, (ob,)


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 100_000), n=st.integers(2, 7))
def test_random_scenes_keep_the_minimum_or_raise(seed, n):
    trajs, obstacles = _scene(seed, n)
    cfg = SwarmConfig(share="split", obstacles=obstacles, obstacle_clearance_m=0.5, seed=seed)
    for tr in trajs:  # a start inside an obstacle cannot be planned: the check must say so
        if obstacles[0].distance_and_normal(tr.pos_enu_m[:1])[0][0] < 0.5:
            with pytest.raises(SeparationError):
                plan_swarm(trajs, n, cfg=cfg)
            return
    try:
        plan = plan_swarm(trajs, n, cfg=cfg)
    except SeparationError as e:
        assert e.value is not None and e.value < e.limit
        return
    assert _brute_min_separation(plan.trajectories, dt=0.02) >= 1.5 - 1e-6
    assert _brute_clearance(plan.trajectories, obstacles[0], dt=0.02) >= 0.5 - 2e-3


def test_homes_transit_and_landing():
    th = np.linspace(0, 2 * np.pi, 60)
    circle = _timed(np.column_stack([2 * np.cos(th), np.zeros(60), 12 + 2 * np.sin(th)]), 1.0)
    homes = np.column_stack([np.arange(6) * 2.5, np.full(6, -15.0), np.zeros(6)])
    plan = plan_swarm([circle], 6, homes, SwarmConfig(formation="grid", spacing_m=6.0))
    assert _brute_min_separation(plan.trajectories, dt=0.02) >= 1.5 - 1e-6
    t_draw = []
    for v, tr in enumerate(plan.trajectories):
        # starts above its own home, ends above a landing spot (the homes), light off there
        np.testing.assert_allclose(tr.pos_enu_m[0, :2], homes[v, :2], atol=1e-6)
        assert any(np.allclose(tr.pos_enu_m[-1, :2], h[:2], atol=1e-6) for h in homes)
        assert not tr.light_on[0] and not tr.light_on[-1]
        t_draw.append(plan.references[v].t_s[np.argmax(plan.references[v].light_on)])
    assert max(t_draw) - min(t_draw) < 1e-9  # all draw together


def test_bad_input():
    tr = _line([0, 0, 10], [5, 0, 10])
    with pytest.raises(PlanError, match="homes_enu_m"):
        plan_swarm([tr], 2, np.zeros((3, 3)))
    with pytest.raises(PlanError, match="n_vehicles"):
        plan_swarm([tr], 0)
    with pytest.raises(PlanError, match="formation"):
        SwarmConfig(formation="star")
    with pytest.raises(PlanError, match="strictly increasing"):
        deconflict(np.array([0.0, 0.0]), lambda k: np.zeros((1, 3)), 1, DeconflictConfig())
    with pytest.raises(PlanError, match="shape"):
        deconflict(np.array([0.0, 1.0]), lambda k: np.zeros((2, 3)), 1, DeconflictConfig())


@settings(max_examples=6, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 100_000))
def test_a_random_shuffle_of_a_grid_with_feasible_legs_is_always_resolved(seed):
    """Rest-to-rest legs (as the pipeline times them) between shuffled grid slots 3 m apart:
    every drone crosses the crowd, and the field must find a plan, not raise."""
    from mission.assignment import transit_leg
    from mission.formation import formation_offsets

    rng = np.random.default_rng(seed)
    n = 12
    slots = formation_offsets("grid", n, 3.0) + np.array([0, 0, 15])
    goals = slots[rng.permutation(n)]
    trajs = []
    for a, b in zip(slots, goals, strict=True):
        t, p = transit_leg(a, b, float(rng.uniform(0.5, 2.0)), 1.0)
        trajs.append(Trajectory(t, p, np.ones(len(t), bool)))
    plan = plan_swarm(trajs, n, cfg=SwarmConfig(share="split", seed=seed))
    assert _brute_min_separation(plan.trajectories, dt=0.02) >= 1.5 - 1e-6
    ends = sorted(tuple(np.round(tr.pos_enu_m[-1], 6)) for tr in plan.trajectories)
    np.testing.assert_allclose(ends, sorted(tuple(np.round(g, 6)) for g in goals), atol=1e-3)
    for tr, ref in zip(plan.trajectories, plan.references, strict=True):
        np.testing.assert_array_equal(tr.pos_enu_m[-1], ref.pos_enu_m[-1])


def test_a_bystander_is_untouched_while_others_give_way():
    a = _line([-15, 0, 10], [15, 0, 10])
    b = _line([15, 0, 10], [-15, 0, 10])
    far = _line([-15, 30, 10], [15, 30, 10])
    plan = plan_swarm([a, b, far], 3, cfg=SwarmConfig(share="split"))
    deviated = [d > 0 for d in plan.max_deviation_m]
    assert sum(deviated) == 2
    i = deviated.index(False)
    assert plan.trajectories[i] is plan.references[i]


def test_indoor_scale_head_on():
    from mission.separation import INDOOR_MIN_SEPARATION_M

    a = _line([-2, 0, 1], [2, 0, 1], speed=0.5)
    b = _line([2, 0, 1], [-2, 0, 1], speed=0.5)
    plan = plan_swarm([a, b], 2, cfg=SwarmConfig(share="split",
                                                 min_separation_m=INDOOR_MIN_SEPARATION_M))
    sep = _brute_min_separation(plan.trajectories)
    assert INDOOR_MIN_SEPARATION_M - 1e-6 <= sep < 1.0
    assert max(plan.max_deviation_m) < 0.5  # scaled to the room, not to 1.5 m outdoors


def test_compose_keeps_reference_samples_outside_deviated_stretches():
    from mission.swarm import _compose

    t = np.linspace(0.0, 10.0, 201)  # reference sampled every 0.05 s
    ref = Trajectory(t, np.column_stack([t, np.sin(t), np.full_like(t, 10.0)]), t < 8.0)
    grid = np.arange(0.0, 10.0 + 1e-9, 0.1)
    dev = np.zeros((len(grid), 3))
    dev[30:41, 2] = np.hanning(11)  # a bump between t = 3.0 and 4.0
    out = _compose(ref, grid, dev)
    assert np.all(np.diff(out.t_s) >= 0.025 - 1e-9)
    outside = (out.t_s < 2.9 - 0.025) | (out.t_s > 4.1 + 0.025)
    ref_at = {round(x, 9): i for i, x in enumerate(t)}
    for k in np.flatnonzero(outside):
        i = ref_at[round(float(out.t_s[k]), 9)]  # an original sample, unchanged
        np.testing.assert_array_equal(out.pos_enu_m[k], ref.pos_enu_m[i])
        assert out.light_on[k] == ref.light_on[i]
    on_grid = np.isin(np.round(out.t_s, 9), np.round(grid[29:42], 9))
    assert on_grid.sum() == 13
    expect = np.column_stack([out.t_s, np.sin(out.t_s), 10.0 + np.interp(out.t_s, grid, dev[:, 2])])
    np.testing.assert_allclose(out.pos_enu_m[on_grid], expect[on_grid], atol=2e-3)
    assert _compose(ref, grid, np.zeros_like(dev)) is ref
