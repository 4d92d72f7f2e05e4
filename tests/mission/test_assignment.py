"""Sharing and assignment: optimal against brute force on small cases; cutting keeps the drawing."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mission.assignment import (
    balance_by_length,
    chain,
    cut_by_length,
    optimal_assignment,
    pieces_per_stroke,
    share_work,
    transit_leg,
)
from mission.errors import InfeasibleError, PlanError
from mission.formation import formation_offsets
from mission.model import Trajectory


def _line(a, b, speed=1.0, n=11, t0=0.0) -> Trajectory:
    a, b = np.asarray(a, float), np.asarray(b, float)
    f = np.linspace(0, 1, n)
    p = a + f[:, None] * (b - a)
    t = t0 + f * np.linalg.norm(b - a) / speed
    return Trajectory(t, p, np.ones(n, bool))


@settings(max_examples=30, deadline=None)
@given(n=st.integers(1, 6), extra=st.integers(0, 2), seed=st.integers(0, 10_000))
def test_assignment_is_optimal_against_brute_force(n, extra, seed):
    rng = np.random.default_rng(seed)
    a = rng.uniform(-20, 20, (n, 3))
    b = rng.uniform(-20, 20, (n + extra, 3))
    got = optimal_assignment(a, b)
    assert len(set(got.tolist())) == n
    cost = np.linalg.norm(a[:, None] - b[None], axis=2)
    best = min(sum(cost[i, p[i]] for i in range(n))
               for p in itertools.permutations(range(n + extra), n))
    assert cost[np.arange(n), got].sum() == pytest.approx(best, rel=1e-12, abs=1e-12)


def test_assignment_input_errors():
    with pytest.raises(PlanError, match="only 1 targets"):
        optimal_assignment(np.zeros((2, 3)), np.zeros((1, 3)))
    with pytest.raises(PlanError, match="finite"):
        optimal_assignment(np.full((1, 3), np.nan), np.zeros((1, 3)))
    with pytest.raises(InfeasibleError, match="limit of 3"):
        optimal_assignment(np.zeros((4, 3)), np.zeros((4, 3)), max_assignment_n=3)


@settings(max_examples=40, deadline=None)
@given(lengths=st.lists(st.floats(0.1, 50.0), min_size=1, max_size=7), bins=st.integers(1, 4))
def test_length_balance_is_within_lpt_bound_of_brute_force(lengths, bins):
    got = balance_by_length(lengths, bins)
    assert sorted(i for b in got for i in b) == list(range(len(lengths)))
    worst = max(sum(lengths[i] for i in b) for b in got)
    best = min(max(sum(lengths[i] for i in range(len(lengths)) if lab[i] == k)
                   for k in range(bins))
               for lab in itertools.product(range(bins), repeat=len(lengths)))
    assert worst <= 4.0 / 3.0 * best + 1e-9
    if len(lengths) >= bins:
        assert all(got)  # nobody idles while there is work


def test_balance_with_zero_lengths_still_gives_everyone_work():
    assert all(balance_by_length([0.0, 0.0, 0.0], 3))


def test_pieces_per_stroke_is_proportional():
    assert pieces_per_stroke([10.0, 30.0], 4) == [1, 3]
    assert pieces_per_stroke([1.0, 1.0, 1.0], 3) == [1, 1, 1]
    assert sum(pieces_per_stroke([3.0, 7.0, 1.0], 10)) == 10
    with pytest.raises(PlanError, match="2 pieces for 3 strokes"):
        pieces_per_stroke([1.0, 1.0, 1.0], 2)


@settings(max_examples=30, deadline=None)
@given(k=st.integers(1, 7), seed=st.integers(0, 1000))
def test_cut_keeps_the_path_and_its_timing(k, seed):
    rng = np.random.default_rng(seed)
    p = np.cumsum(rng.uniform(-1, 1, (15, 3)), axis=0)
    t = np.cumsum(rng.uniform(0.1, 1.0, 15))
    tr = Trajectory(t, p, np.ones(15, bool))
    pieces = cut_by_length(tr, k)
    assert len(pieces) == k
    assert sum(pc.length_m for pc in pieces) == pytest.approx(tr.length_m, rel=1e-9)
    assert sum(pc.duration_s for pc in pieces) == pytest.approx(tr.duration_s, rel=1e-9)
    for pc in pieces:
        assert pc.t_s[0] == 0.0
        assert pc.length_m == pytest.approx(tr.length_m / k, rel=1e-9)
    np.testing.assert_allclose(pieces[0].pos_enu_m[0], p[0])
    np.testing.assert_allclose(pieces[-1].pos_enu_m[-1], p[-1])
    for a, b in itertools.pairwise(pieces):
        np.testing.assert_allclose(a.pos_enu_m[-1], b.pos_enu_m[0], atol=1e-12)


def test_chain_joins_with_light_off_transit():
    a = _line([0, 0, 10], [4, 0, 10], t0=5.0)
    b = _line([4, 2, 10], [0, 2, 10], t0=0.0)
    c = chain([a, b], transit_speed_m_s=1.0, transit_acc_m_s2=1.0)
    assert c.t_s[0] == 0.0 and np.all(np.diff(c.t_s) > 0)
    # the 2 m transit rest to rest at 1 m/s, 1 m/s² takes 2 + 1 s; b keeps its own timing (4 s)
    assert c.duration_s == pytest.approx(4.0 + 3.0 + 4.0)
    first_b = len(c) - len(b)
    np.testing.assert_allclose(c.pos_enu_m[first_b], b.pos_enu_m[0])
    assert not np.any(c.light_on[len(a):first_b + 1])  # the transit leg is dark
    assert np.all(c.light_on[first_b + 1:])
    np.testing.assert_allclose(np.diff(c.t_s[first_b:]), np.diff(b.t_s))


def test_transit_leg_is_rest_to_rest_within_limits():
    t, p = transit_leg(np.zeros(3), np.array([10.0, 0, 0]), 2.0, 1.0)
    assert t[-1] == pytest.approx(10 / 2 + 2 / 1)
    v = np.diff(p[:, 0]) / np.diff(t)
    assert v.max() <= 2.0 + 1e-9 and v[0] < 0.3 and v[-1] < 0.3
    t, p = transit_leg(np.zeros(3), np.array([1.0, 0, 0]), 2.0, 1.0)  # too short to cruise
    assert t[-1] == pytest.approx(2.0)
    np.testing.assert_allclose(p[-1], [1, 0, 0])


def test_share_copy_offsets_each_drone():
    tr = _line([0, 0, 10], [5, 0, 10])
    off = formation_offsets("line", 3, 2.0, heading_deg=90)
    work = share_work([tr], 3, "copy", off)
    for w, o in zip(work, off, strict=True):
        np.testing.assert_allclose(w.pos_enu_m - tr.pos_enu_m, np.tile(o, (len(tr), 1)), atol=1e-12)
        np.testing.assert_allclose(w.t_s, tr.t_s)
    with pytest.raises(PlanError, match="offsets are required"):
        share_work([tr], 3, "copy")


def test_share_split_is_faster_and_covers_the_drawing():
    strokes = [_line([0, 0, 10], [9, 0, 10]), _line([0, 3, 10], [3, 3, 10])]
    work = share_work(strokes, 4, "split")
    assert len(work) == 4
    assert sum(w.length_m for w in work) == pytest.approx(12.0)
    assert max(w.duration_s for w in work) == pytest.approx(3.0)  # 9 m in 3 pieces, 3 m alone
    many = [_line([0, i, 10], [i + 1, i, 10]) for i in range(5)]  # lengths 1..5
    work = share_work(many, 2, "split", transit_speed_m_s=100.0)
    lit = [w.length_m for w in work]
    assert len(work) == 2 and min(lit) >= 6.0  # 15 m of strokes balanced as 8 / 7 (+ transit)
    with pytest.raises(PlanError, match="unknown mode"):
        share_work(many, 2, "scatter")
