"""Certifying the auction's assignment on all N·M pairs, not only on the candidate graph.

The auction (`mission.auction`) is optimal on its candidate graph. It is optimal for the whole
problem when its prices satisfy ε-complementary slackness on every pair: distance_ij + price_j >=
value_i - ε for all i, j, where value_i is what source i pays for its own target (Bertsekas: with
integer costs and ε < 1/N the assignment is then optimal). `violating_pairs` checks that on all
pairs, streamed in blocks of sources (O(N·M) time, O(block·M) memory, distances through one matrix
product per block); the pairs that may break it become candidates (`widened`), the auction runs
again from its prices, and `certified_matching` repeats that until no pair breaks it (the result
is then the optimum of the whole problem for distances rounded to 1 µm, so within N µm of the
exact optimum) or `max_rounds` are spent (then `certified` is False: optimal on the graph only).

The product path (`mission.assignment.sparse_assignment`) does not run this check: at 16,000
vehicles each pass computes 2.6·10^8 distances. The benchmark and the tests use it to measure the
product's gap to the true optimum where the dense Hungarian does not fit.
"""

from __future__ import annotations

import numpy as np

from mission.auction import (
    MICROMETRES_PER_M,
    CandidateGraph,
    Matching,
    _Auction,
    candidate_graph,
    epsilon_schedule,
)

BLOCK = 1024
#: at most this many new candidates per source and round
ADDED_PER_ROUND = 16


def _margin_um(a: np.ndarray, b: np.ndarray) -> float:
    """What the matrix-product distances may miss by: their rounding to 1 µm (0.5 µm) and the
    cancellation in |a|² + |b|² - 2a·b (at most 1e-7 of the largest coordinate norm)."""
    r = max(float(np.abs(a).max(initial=0.0)), float(np.abs(b).max(initial=0.0))) * 2.0
    return 1.0 + 1e-7 * r * MICROMETRES_PER_M


def violating_pairs(a: np.ndarray, b: np.ndarray, price_um: np.ndarray, value_um: np.ndarray,
                    eps_um: float, graph_targets: np.ndarray,
                    added: int = ADDED_PER_ROUND) -> tuple[np.ndarray, np.ndarray]:
    """(rows, cols) of pairs outside the graph with distance + price < value - ε + margin, at
    most `added` per source (the lowest first). Empty: ε-CS holds on every pair."""
    centre = b.mean(axis=0)
    a, b = a - centre, b - centre
    margin = _margin_um(a, b)
    b2 = np.einsum("ij,ij->i", b, b)
    out_r, out_c = [], []
    for s in range(0, len(a), BLOCK):
        blk = a[s:s + BLOCK]
        red = np.einsum("ij,ij->i", blk, blk)[:, None] + b2[None, :] - 2.0 * (blk @ b.T)
        np.maximum(red, 0.0, out=red)
        np.sqrt(red, out=red)
        red *= MICROMETRES_PER_M
        red += price_um[None, :]
        red[np.arange(len(blk))[:, None], graph_targets[s:s + BLOCK]] = np.inf
        limit = (value_um[s:s + BLOCK] - eps_um + margin)[:, None]
        rows = np.flatnonzero((red < limit).any(axis=1))
        if len(rows) == 0:
            continue
        sub = red[rows]
        k = min(added, sub.shape[1])
        cols = np.argpartition(sub, k - 1, axis=1)[:, :k]
        keep = (np.take_along_axis(sub, cols, axis=1) < limit[rows]).ravel()
        out_r.append(np.repeat(rows + s, k)[keep])
        out_c.append(cols.ravel()[keep])
    if not out_r:
        return np.empty(0, dtype=np.intp), np.empty(0, dtype=np.intp)
    return np.concatenate(out_r), np.concatenate(out_c)


def widened(g: CandidateGraph, a: np.ndarray, b: np.ndarray, rows: np.ndarray,
            cols: np.ndarray) -> CandidateGraph:
    """`g` with the pairs (rows, cols) added (not in g yet), each row padded to the same width."""
    n, k = g.targets.shape
    count = np.bincount(rows, minlength=n)
    extra = int(count.max(initial=0))
    targets = np.concatenate([g.targets, np.repeat(g.targets[:, :1], extra, axis=1)], axis=1)
    cost = np.concatenate([g.cost_um, np.full((n, extra), np.inf)], axis=1)
    order = np.argsort(rows, kind="stable")
    rows, cols = rows[order], cols[order]
    first = np.concatenate([[0], np.cumsum(count)])[:-1]
    slot = k + np.arange(len(rows)) - first[rows]
    targets[rows, slot] = cols
    cost[rows, slot] = np.rint(np.linalg.norm(a[rows] - b[cols], axis=1) * MICROMETRES_PER_M)
    return CandidateGraph(targets, cost, g.n_targets)


def _worst_violation_um(run: _Auction) -> float:
    """How far the worst source is from ε-CS on the (widened) graph: its value - its best."""
    g = run.g
    return float(np.max(run.values() - np.min(g.cost_um + run.price[g.targets], axis=1)))


def certified_matching(a: np.ndarray, b: np.ndarray, neighbours: int,
                       max_rounds: int = 20) -> Matching:
    """The auction on the candidate graph, then rounds of `violating_pairs` → `widened` → the
    auction again (ε-scaling restarted at the worst violation, prices kept), until ε-CS holds
    on all pairs (`certified`) or after `max_rounds`. Square problems only."""
    n = len(a)
    g = candidate_graph(a, b, neighbours)
    if len(b) != n:
        raise ValueError(f"certify: {n} sources and {len(b)} targets (square only)")
    schedule = epsilon_schedule(g.cost_um, n)
    run = _Auction(g)
    budget = 2000 * n + 100_000
    todo = schedule
    for r in range(max_rounds + 1):
        for eps in todo:
            if not run.phase(eps, budget):
                return Matching(run.target_of.copy(), "auction", run.bids, len(schedule),
                                eps, run.price.copy(), False, r)
        rows, cols = violating_pairs(a, b, run.price, run.values(), schedule[-1],
                                     run.g.targets)
        if len(rows) == 0:
            return Matching(run.target_of.copy(), "auction", run.bids, len(schedule),
                            schedule[-1], run.price.copy(), True, r)
        run.g = widened(run.g, a, b, rows, cols)
        worst = _worst_violation_um(run)
        todo = [worst, *(e for e in schedule if e < worst)]
    return Matching(run.target_of.copy(), "auction", run.bids, len(schedule), schedule[-1],
                    run.price.copy(), False, max_rounds)
