"""The sparse assignment's auction (`mission.auction`) and its all-pairs certificate
(`mission.auction_certify`), each measured against an independent solver: brute force over
permutations, scipy's dense `linear_sum_assignment`, scipy's sparse LAPJVsp on the same graph,
and the weak-duality lower bound computed here from the returned prices."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import linear_sum_assignment
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import min_weight_full_bipartite_matching

from mission.assignment import sparse_assignment
from mission.auction import CandidateGraph, auction_matching, candidate_graph
from mission.auction_certify import certified_matching, violating_pairs, widened
from mission.formation import formation_offsets


def _cost_um(a, b, target_of) -> float:
    """Total distance in integer micrometres (the auction's objective), computed here."""
    return float(np.rint(np.linalg.norm(a - b[target_of], axis=1) * 1e6).sum())


def _scipy_graph_optimum_um(a, b, g) -> float:
    """scipy's LAPJVsp on the same candidate pairs, weights computed here (+1 µm: no zero)."""
    n = len(a)
    rows = np.repeat(np.arange(n), g.targets.shape[1])
    cols = g.targets.ravel()
    key = np.unique(rows * len(b) + cols)
    rows, cols = key // len(b), key % len(b)
    w = np.rint(np.linalg.norm(a[rows] - b[cols], axis=1) * 1e6) + 1.0
    r, c = min_weight_full_bipartite_matching(csr_matrix((w, (rows, cols)), shape=(n, len(b))))
    out = np.empty(n, dtype=int)
    out[r] = c
    return _cost_um(a, b, out)


def _dense_optimum_m(a, b) -> float:
    cost = np.linalg.norm(a[:, None, :] - b[None, :, :], axis=2)
    r, c = linear_sum_assignment(cost)
    return float(cost[r, c].sum())


@settings(max_examples=40, deadline=None)
@given(n=st.integers(1, 7), k=st.integers(1, 7), seed=st.integers(0, 10_000))
def test_sparse_assignment_with_every_target_a_candidate_is_the_brute_force_optimum(n, k, seed):
    rng = np.random.default_rng(seed)
    a, b = rng.uniform(-20, 20, (n, 3)), rng.uniform(-20, 20, (n, 3))
    got = sparse_assignment(a, b, neighbours=n)
    assert sorted(got.tolist()) == list(range(n))
    cost = np.rint(np.linalg.norm(a[:, None] - b[None], axis=2) * 1e6)
    best = min(sum(cost[i, p[i]] for i in range(n)) for p in itertools.permutations(range(n)))
    assert _cost_um(a, b, got) == best


@settings(max_examples=40, deadline=None)
@given(n=st.integers(2, 300), k=st.integers(1, 12), seed=st.integers(0, 10_000),
       layout=st.sampled_from(["random", "clustered", "grid", "coincident"]))
def test_auction_is_the_optimum_of_its_graph_as_scipy_lapjvsp_finds_it(n, k, seed, layout):
    rng = np.random.default_rng(seed)
    if layout == "random":
        a, b = rng.uniform(0, 50, (n, 3)), rng.uniform(0, 50, (n, 3))
    elif layout == "clustered":
        a = rng.normal(0, 1, (n, 3)) + rng.integers(0, 2, (n, 1)) * 40.0
        b = rng.normal(20, 1, (n, 3))
    elif layout == "grid":  # many equal distances
        a = formation_offsets("grid", n, 4.0)
        b = formation_offsets("grid", n, 4.0)[rng.permutation(n)] + [2.0, 0.0, 0.0]
    else:
        a, b = np.zeros((n, 3)), np.zeros((n, 3))
    g = candidate_graph(a, b, k)
    found = auction_matching(g)
    assert found.method == "auction"
    assert sorted(found.target_of.tolist()) == list(range(n))
    assert _cost_um(a, b, found.target_of) == _scipy_graph_optimum_um(a, b, g)


def test_over_its_bid_budget_the_auction_hands_the_graph_to_lapjvsp():
    rng = np.random.default_rng(5)
    a, b = rng.uniform(0, 50, (200, 3)), rng.uniform(0, 50, (200, 3))
    g = candidate_graph(a, b, 6)
    found = auction_matching(g, max_bids=10)
    assert found.method == "lapjvsp"
    assert _cost_um(a, b, found.target_of) == _scipy_graph_optimum_um(a, b, g)


def test_translated_and_scaled_grids_are_matched_exactly():
    a = formation_offsets("grid", 2500, 4.0)
    shift = np.array([30.0, -12.0, 8.0])
    np.testing.assert_array_equal(sparse_assignment(a, a + shift), np.arange(2500))
    rng = np.random.default_rng(1)
    homes = formation_offsets("grid", 900, 3.0) + rng.uniform(-0.5, 0.5, (900, 3)) * [1, 1, 0]
    sky = formation_offsets("grid", 900, 8.0) + np.array([20.0, 0.0, 30.0])
    got = np.linalg.norm(homes - sky[sparse_assignment(homes, sky)], axis=1).sum()
    # the plain 64 nearest targets alone miss this optimum (the candidates crowd at the centre)
    assert got == pytest.approx(_dense_optimum_m(homes, sky), rel=1e-9)


def test_random_layout_is_within_a_hundredth_of_a_percent_of_the_dense_optimum():
    rng = np.random.default_rng(0)
    a, b = rng.uniform(0, 100, (1500, 3)), rng.uniform(0, 100, (1500, 3))
    got = np.linalg.norm(a - b[sparse_assignment(a, b)], axis=1).sum()
    opt = _dense_optimum_m(a, b)
    assert opt <= got <= opt * 1.0001


def test_violating_pairs_finds_the_optimal_pair_missing_from_the_graph():
    # two sources, two targets; the graph only holds the crossed (worse) pairing
    a = np.array([[0.0, 0, 0], [10.0, 0, 0]])
    b = np.array([[0.5, 0, 0], [9.5, 0, 0]])
    g = candidate_graph(a, b, 1)
    assert g.targets[:, 0].tolist() == [0, 1]  # nearest first
    crossed = np.array([[1], [0]])
    bad = CandidateGraph(crossed, np.rint(np.linalg.norm(a - b[[1, 0]], axis=1)[:, None] * 1e6),
                         2)
    found = auction_matching(bad)
    assert found.target_of.tolist() == [1, 0]
    value = bad.cost_um[:, 0] + found.price_um[found.target_of]
    rows, cols = violating_pairs(a, b, found.price_um, value, found.eps_final_um, bad.targets)
    assert sorted(zip(rows.tolist(), cols.tolist(), strict=True)) == [(0, 0), (1, 1)]
    wide = widened(bad, a, b, rows, cols)
    assert auction_matching(wide).target_of.tolist() == [0, 1]


@pytest.mark.parametrize("layout", ["random", "clustered"])
def test_certified_matching_is_the_dense_optimum_and_its_prices_prove_it(layout):
    rng = np.random.default_rng(2)
    n = 600
    if layout == "random":
        a, b = rng.uniform(0, 80, (n, 3)), rng.uniform(0, 80, (n, 3))
    else:
        a = rng.normal(0, 3, (n, 3)) + rng.integers(0, 3, (n, 1)) * 30.0
        b = rng.normal(30, 3, (n, 3))
    found = certified_matching(a, b, neighbours=4)  # a sparse start: rounds must add pairs
    assert found.certified and found.rounds >= 1
    got = np.linalg.norm(a - b[found.target_of], axis=1).sum()
    opt = _dense_optimum_m(a, b)
    assert got == pytest.approx(opt, abs=n * 1e-6)
    # weak duality, independent of how the prices were found: any prices give a lower bound
    p = found.price_um / 1e6
    d = np.linalg.norm(a[:, None, :] - b[None, :, :], axis=2)
    lower = float((d + p[None, :]).min(axis=1).sum() - p.sum())
    assert lower <= opt + 1e-6
    assert got - lower <= n * 2e-6
