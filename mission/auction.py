"""Minimum-distance assignment at drone-show scale: a sparse candidate graph solved by an
ε-scaling auction (Bertsekas), exact on that graph.

`sparse_assignment` (in `mission.assignment`) calls `candidate_graph` then `auction_matching`.

Candidate graph, O(N·k) memory: source i may go to its `k` nearest targets (k-d tree), to the `k`
targets nearest to i mapped onto the target layout axis by axis (centred, scaled by the ratio of
the standard deviations: a translated layout then contains the pure translation, and a 3 m ground
grid matched to an 8 m sky grid contains the scaled-up pairing that the plain nearest targets
miss), and to one target of a full matching by sorted order (`_sorted_pairing`), so the graph
always has a full matching. Distances are rounded to integer micrometres.

Auction (minimisation form): each unassigned source bids for the target with the lowest
distance + price, raising that price by the gap to its second best + ε; the highest bid wins, the
previous owner bids again. A phase ends when every source holds a target; ε is divided by 8 from
the median nearest distance down to below 1/N µm, and each phase keeps the assignments that still
satisfy ε-complementary slackness. With integer costs and ε < 1/N the final assignment is optimal
on the graph (Bertsekas, "Linear Network Optimization", prop. 4.1), the same optimum as scipy's
exact sparse LAPJVsp (`min_weight_full_bipartite_matching`) on the same graph. Rounds with many
unassigned sources are vectorised (Jacobi: all bid at once); the last few bidders of a phase bid
one at a time (Gauss-Seidel), which spares thousands of tiny vectorised rounds.

Only square problems (as many targets as sources) use the auction: with spare targets a forward
auction with ε-scaling is not optimal without a reverse phase, so those go to LAPJVsp on the same
graph (exact, slower: `lapjvsp_matching`). A run that exceeds its bid budget (`max_bids`) also
falls back to LAPJVsp, so the answer is always the graph's optimum.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

MICROMETRES_PER_M = 1e6
EPSILON_FACTOR = 8.0
#: below this many unassigned sources a phase bids one at a time (Gauss-Seidel)
SEQUENTIAL_BIDDERS = 16


@dataclass(frozen=True)
class CandidateGraph:
    """targets (N, K) candidate target indices of each source, sorted; cost_um (N, K) their
    distances in integer micrometres (inf where a candidate repeats); n_targets: M."""

    targets: np.ndarray
    cost_um: np.ndarray
    n_targets: int


@dataclass(frozen=True)
class Matching:
    """target_of (N,) the target of each source; method "auction" or "lapjvsp"; bids (auction);
    phases (ε values used); eps_final_um; price_um (M,) the auction's prices (None for LAPJVsp);
    certified: the ε-optimality was checked on all N·M pairs (`certified_matching`), rounds:
    how many times candidates were added for that."""

    target_of: np.ndarray
    method: str
    bids: int
    phases: int
    eps_final_um: float
    price_um: np.ndarray | None = None
    certified: bool = False
    rounds: int = 0


def _scaled_onto(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a mapped onto b's layout axis by axis: centred, scaled by std(b)/std(a) where std(a) > 0."""
    sa, sb = a.std(axis=0), b.std(axis=0)
    flat = sa <= 1e-9
    scale = np.where(flat, 1.0, sb / np.where(flat, 1.0, sa))
    return (a - a.mean(axis=0)) * scale + b.mean(axis=0)


def _sorted_pairing(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """A full matching (distinct targets) by sorting both sets lexicographically: feasibility."""
    order_a = np.lexsort(a.T[::-1])
    order_b = np.lexsort(b.T[::-1])
    out = np.empty(len(a), dtype=np.intp)
    out[order_a] = order_b[: len(a)]
    return out


def candidate_graph(a: np.ndarray, b: np.ndarray, neighbours: int) -> CandidateGraph:
    """The candidates of the module docstring for sources a (N, 3) and targets b (M >= N, 3)."""
    n, m = len(a), len(b)
    k = min(max(1, int(neighbours)), m)
    tree = cKDTree(b)
    near = np.asarray(tree.query(a, k=k)[1]).reshape(n, k)
    mapped = np.asarray(tree.query(_scaled_onto(a, b), k=k)[1]).reshape(n, k)
    cols = np.concatenate([near, mapped, _sorted_pairing(a, b)[:, None]], axis=1)
    cols.sort(axis=1)
    repeat = np.zeros(cols.shape, dtype=bool)
    repeat[:, 1:] = cols[:, 1:] == cols[:, :-1]
    cost = np.rint(np.linalg.norm(a[:, None, :] - b[cols], axis=2) * MICROMETRES_PER_M)
    cost[repeat] = np.inf
    return CandidateGraph(cols, cost, m)


def epsilon_schedule(cost_um: np.ndarray, n: int) -> list[float]:
    """ε per phase: from the median nearest-candidate distance, / EPSILON_FACTOR, to < 1/n µm."""
    eps_final = 1.0 / (n + 1)
    eps = max(float(np.median(np.min(cost_um, axis=1))), eps_final)
    out = [eps]
    while out[-1] > eps_final:
        out.append(max(out[-1] / EPSILON_FACTOR, eps_final))
    return out


class _Auction:
    """Prices and the current (partial) assignment of one auction run."""

    def __init__(self, g: CandidateGraph) -> None:
        finite = g.cost_um[np.isfinite(g.cost_um)]
        self.g = g
        self.price = np.zeros(g.n_targets)
        self.owner = np.full(g.n_targets, -1, dtype=np.intp)
        self.target_of = np.full(len(g.targets), -1, dtype=np.intp)
        # a source with a single candidate raises its price by this much (any finite value works)
        self.big = float(finite.max()) + 1.0 if finite.size else 1.0
        self.bids = 0

    def violators(self, eps: float) -> np.ndarray:
        """Sources without a target or whose target is more than eps above their best."""
        g = self.g
        value = g.cost_um + self.price[g.targets]
        held = self.target_of >= 0
        own = np.full(len(value), np.inf)
        rows = np.flatnonzero(held)
        pos = np.argmax(g.targets[rows] == self.target_of[rows, None], axis=1)
        own[rows] = value[rows, pos]
        bad = own > value.min(axis=1) + eps
        out = np.flatnonzero(bad)
        freed = self.target_of[out]
        self.owner[freed[freed >= 0]] = -1
        self.target_of[out] = -1
        return out

    def values(self) -> np.ndarray:
        """(N,) what each source pays: distance + price of its target (every source holds one)."""
        g = self.g
        pos = np.argmax(g.targets == self.target_of[:, None], axis=1)
        rows = np.arange(len(g.targets))
        return g.cost_um[rows, pos] + self.price[self.target_of]

    def _best_two(self, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        value = self.g.cost_um[rows] + self.price[self.g.targets[rows]]
        r = np.arange(len(rows))
        j = np.argmin(value, axis=1)
        best = value[r, j]
        value[r, j] = np.inf
        second = value.min(axis=1)
        second = np.where(np.isfinite(second), second, best + self.big)
        return self.g.targets[rows, j], best, second

    def jacobi_round(self, bidders: np.ndarray, eps: float) -> np.ndarray:
        """All `bidders` bid at once; the highest bid per target wins. Returns the next bidders."""
        target, best, second = self._best_two(bidders)
        bid = self.price[target] + (second - best) + eps
        order = np.lexsort((-bid, target))
        sorted_t = target[order]
        win = order[np.concatenate([[True], sorted_t[1:] != sorted_t[:-1]])]
        won_t, won_s = target[win], bidders[win]
        prev = self.owner[won_t]
        prev = prev[prev >= 0]
        self.target_of[prev] = -1
        self.owner[won_t] = won_s
        self.target_of[won_s] = won_t
        self.price[won_t] = bid[win]
        self.bids += len(bidders)
        lost = np.ones(len(bidders), dtype=bool)
        lost[win] = False
        return np.concatenate([bidders[lost], prev])

    def sequential(self, bidders: list[int], eps: float, max_bids: int) -> bool:
        """Bid one at a time until everyone holds a target; False when over `max_bids`."""
        cost, targets, price = self.g.cost_um, self.g.targets, self.price
        owner, target_of, big = self.owner, self.target_of, self.big
        while bidders:
            if self.bids > max_bids:
                return False
            i = bidders.pop()
            value = cost[i] + price[targets[i]]
            lo = int(value.argmin())
            best = float(value[lo])
            value[lo] = np.inf
            second = float(value.min())
            if second == np.inf:
                second = best + big
            t = int(targets[i, lo])
            price[t] += second - best + eps
            prev = int(owner[t])
            owner[t] = i
            target_of[i] = t
            self.bids += 1
            if prev >= 0:
                target_of[prev] = -1
                bidders.append(prev)
        return True

    def phase(self, eps: float, max_bids: int) -> bool:
        """One ε phase from the assignments that still satisfy ε-CS; False when over budget."""
        bidders = self.violators(eps)
        while len(bidders) > SEQUENTIAL_BIDDERS:
            if self.bids > max_bids:
                return False
            bidders = self.jacobi_round(bidders, eps)
        return self.sequential(bidders.tolist(), eps, max_bids)


def auction_matching(g: CandidateGraph, max_bids: int | None = None) -> Matching:
    """The optimum of the square graph `g` (N sources, N targets) by the ε-scaling auction;
    LAPJVsp on the same graph if the auction needs more than `max_bids` bids (default 2000·N)."""
    n = len(g.targets)
    if g.n_targets != n:
        raise ValueError(f"auction: {n} sources and {g.n_targets} targets (square only)")
    budget = 2000 * n + 100_000 if max_bids is None else int(max_bids)
    schedule = epsilon_schedule(g.cost_um, n)
    run = _Auction(g)
    for k, eps in enumerate(schedule):
        if not run.phase(eps, budget):
            lap = lapjvsp_matching(g)
            return Matching(lap.target_of, "lapjvsp", run.bids, k, 0.0)
    return Matching(run.target_of.copy(), "auction", run.bids, len(schedule), schedule[-1],
                    run.price.copy())


def lapjvsp_matching(g: CandidateGraph) -> Matching:
    """scipy's exact sparse LAPJVsp on the graph (costs + 1 µm: an exact zero is no edge)."""
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import min_weight_full_bipartite_matching

    n = len(g.targets)
    ok = np.isfinite(g.cost_um).ravel()
    rows = np.repeat(np.arange(n), g.targets.shape[1])[ok]
    w = g.cost_um.ravel()[ok] + 1.0
    graph = csr_matrix((w, (rows, g.targets.ravel()[ok])), shape=(n, g.n_targets))
    r, c = min_weight_full_bipartite_matching(graph)
    out = np.empty(n, dtype=np.intp)
    out[r] = c
    return Matching(out, "lapjvsp", 0, 0, 0.0)
