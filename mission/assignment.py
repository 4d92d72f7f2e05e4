"""Sharing a drawing among drones, and which drone flies which part.

Sharing (`share_work`) turns the drawing's timed trajectories into exactly one "work" trajectory
per drone, each starting at t = 0:

- ``copy``: every drone flies the whole drawing (strokes chained in order, joined by light-off
  transit legs), shifted by its formation slot offset;
- ``split``: the drones draw together, each a part, so the drawing is done sooner. With at least
  as many strokes as drones, whole strokes are balanced by length over the drones (longest first
  to the least loaded one, the LPT rule, within 4/3 of the optimum); with fewer strokes than
  drones, each stroke is cut along its arc length into equal pieces, at least one per stroke, the
  further pieces given where they shorten the longest piece most.

Assignment (`optimal_assignment`) is scipy's `linear_sum_assignment` on the Euclidean distance
matrix: it minimizes the total distance flown from home positions to the work starts, and again
from the work ends to the landing spots. It needs an N × M cost matrix, so it is meant for
N ≤ a few thousand drones (`max_assignment_n`); beyond that `optimal_assignment` raises rather
than silently falling back to a heuristic. At drone-show scale `sparse_assignment` solves the
same problem on a sparse graph in O(N·k) memory (`mission.auction`): each drone's k nearest
targets (k-d tree), the k nearest to it mapped onto the target layout axis by axis, and one
target of a full matching by sorted order; an ε-scaling auction finds the graph's optimum
(distances rounded to 1 µm: the same optimum as scipy's LAPJVsp on that graph, which took
10 s there against the auction's 3.9 s on 16,000 random drones, and its prices certify the
result, `mission.auction_certify`). With k = 64 it is within 0.004 % of the true optimum on
3,000 and 16,000 random drones (`bench/bench_plan.py` measures it, the optimum from the dense
Hungarian at 3,000 and certified on all pairs at 16,000); translated and scaled grid layouts are
matched exactly; crowded candidates (a ground grid onto a vertical wall) came out 1.7 % above.
With spare targets (M > N) the graph goes to LAPJVsp instead.
`assign` picks dense up to `DENSE_ASSIGNMENT_N` drones, sparse beyond.
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Callable

import numpy as np
from scipy.optimize import linear_sum_assignment

from mission.auction import auction_matching, candidate_graph, lapjvsp_matching
from mission.errors import InfeasibleError, PlanError
from mission.model import Trajectory

SHARES: tuple[str, ...] = ("copy", "split")
MAX_ASSIGNMENT_N = 5000


def optimal_assignment(
    from_enu_m: np.ndarray, to_enu_m: np.ndarray, max_assignment_n: int = MAX_ASSIGNMENT_N
) -> np.ndarray:
    """For each source row i, the index of its target: minimal total Euclidean distance.

    from_enu_m: (N, 3), to_enu_m: (M, 3) with M >= N. Returns (N,) int indices, all distinct.
    """
    a = np.asarray(from_enu_m, dtype=float)
    b = np.asarray(to_enu_m, dtype=float)
    if a.ndim != 2 or b.ndim != 2 or a.shape[1] != b.shape[1]:
        raise PlanError(f"assignment: shapes {a.shape} and {b.shape} do not match")
    if b.shape[0] < a.shape[0]:
        raise PlanError(f"assignment: {a.shape[0]} sources but only {b.shape[0]} targets")
    if max(a.shape[0], b.shape[0]) > max_assignment_n:
        raise InfeasibleError(
            f"assignment: {max(a.shape[0], b.shape[0])} drones exceed the optimal assignment's "
            f"limit of {max_assignment_n} (an N x N cost matrix)"
        )
    if not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
        raise PlanError("assignment: positions must be finite")
    cost = np.linalg.norm(a[:, None, :] - b[None, :, :], axis=2)
    rows, cols = linear_sum_assignment(cost)
    out = np.empty(a.shape[0], dtype=int)
    out[rows] = cols
    return out


#: Above this many drones `assign` uses the sparse matching (`sparse_assignment`).
DENSE_ASSIGNMENT_N = 1000
SPARSE_NEIGHBOURS = 64


def sparse_assignment(from_enu_m: np.ndarray, to_enu_m: np.ndarray,
                      neighbours: int = SPARSE_NEIGHBOURS) -> np.ndarray:
    """For each source row i, the index of its target: minimal total Euclidean distance over a
    sparse candidate graph, in O(N·k) memory (`mission.auction`).

    Candidates of source i: its `neighbours` nearest targets, the `neighbours` targets nearest to
    i mapped onto the target layout axis by axis (so a translated or a scaled layout, e.g. a
    ground grid under its sky grid, contains the pure translation or scaling), and one target of
    a full matching by sorted order, so the graph always has a full matching. The matching is
    optimal on that graph (distances rounded to 1 µm): an ε-scaling auction when there are as
    many targets as sources, scipy's LAPJVsp (`min_weight_full_bipartite_matching`) on the same
    graph when there are spare targets. Deterministic.
    """
    a, b = _checked_pair(from_enu_m, to_enu_m)
    if len(a) == 0:
        return np.empty(0, dtype=int)
    g = candidate_graph(a, b, neighbours)
    found = auction_matching(g) if len(b) == len(a) else lapjvsp_matching(g)
    return found.target_of.astype(int)


def assign(from_enu_m: np.ndarray, to_enu_m: np.ndarray) -> np.ndarray:
    """`optimal_assignment` (dense, exact) up to `DENSE_ASSIGNMENT_N` drones, else
    `sparse_assignment` (k-nearest candidates, exact matching on them)."""
    if max(len(from_enu_m), len(to_enu_m)) <= DENSE_ASSIGNMENT_N:
        return optimal_assignment(from_enu_m, to_enu_m)
    return sparse_assignment(from_enu_m, to_enu_m)


def _checked_pair(from_enu_m: np.ndarray, to_enu_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    a = np.asarray(from_enu_m, dtype=float)
    b = np.asarray(to_enu_m, dtype=float)
    if a.ndim != 2 or b.ndim != 2 or a.shape[1] != b.shape[1]:
        raise PlanError(f"assignment: shapes {a.shape} and {b.shape} do not match")
    if b.shape[0] < a.shape[0]:
        raise PlanError(f"assignment: {a.shape[0]} sources but only {b.shape[0]} targets")
    if not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
        raise PlanError("assignment: positions must be finite")
    return a, b


def offset_trajectory(traj: Trajectory, offset_enu_m: np.ndarray) -> Trajectory:
    """The same trajectory shifted in space by `offset_enu_m` (3,) metres."""
    return Trajectory(traj.t_s, traj.pos_enu_m + np.asarray(offset_enu_m, float), traj.light_on,
                      traj.color_rgb)


def shift_time(traj: Trajectory, dt_s: float) -> Trajectory:
    """The same trajectory `dt_s` seconds later."""
    return Trajectory(traj.t_s + dt_s, traj.pos_enu_m, traj.light_on, traj.color_rgb)


def transit_leg(a_enu_m: np.ndarray, b_enu_m: np.ndarray, speed_m_s: float,
                acc_m_s2: float, dt_s: float = 0.2) -> tuple[np.ndarray, np.ndarray]:
    """A straight rest-to-rest leg a → b: trapezoidal speed profile sampled every ≤ dt_s.

    Returns (t_s (m,) from 0, pos_enu_m (m, 3)), m ≥ 2, first a and last b.
    """
    a, b = np.asarray(a_enu_m, float), np.asarray(b_enu_m, float)
    d = float(np.linalg.norm(b - a))
    if d <= 0:
        return np.array([0.0]), a[None, :].copy()
    v, acc = speed_m_s, acc_m_s2
    if d < v * v / acc:  # triangular profile
        v = math.sqrt(d * acc)
    t_acc = v / acc
    total = d / v + t_acc
    t = np.linspace(0.0, total, max(2, math.ceil(total / dt_s)) + 1)
    cruise = v * (t - 0.5 * t_acc)
    s = np.where(t < t_acc, 0.5 * acc * t * t,
                 np.where(t > total - t_acc, d - 0.5 * acc * (total - t) ** 2, cruise))
    s = np.clip(s, 0.0, d)
    return t, a + (s / d)[:, None] * (b - a)


def chain(trajs: list[Trajectory], transit_speed_m_s: float, transit_acc_m_s2: float = 1.0
          ) -> Trajectory:
    """Fly trajectories one after another, starting at t = 0, joined by straight light-off legs.

    The legs are rest-to-rest (`transit_leg`); each trajectory keeps its own timing.
    """
    if not trajs:
        raise PlanError("chain: no trajectories")
    if not transit_speed_m_s > 0:
        raise PlanError(f"chain: transit_speed_m_s must be > 0, got {transit_speed_m_s}")
    ts, ps, ls, cs = [], [], [], []
    t_end = None
    for k, tr in enumerate(trajs):
        if len(tr) == 0:
            raise PlanError(f"chain: trajectory {k} is empty")
        if t_end is None:
            shift = -tr.t_s[0]
        else:
            lt, lp = transit_leg(ps[-1][-1], tr.pos_enu_m[0], transit_speed_m_s,
                                 transit_acc_m_s2)
            if len(lt) > 2:  # the leg's inner samples, light off
                ts.append(lt[1:-1] + t_end)
                ps.append(lp[1:-1])
                ls.append(np.zeros(len(lt) - 2, bool))
                cs.append(np.tile(tr.color_rgb[0], (len(lt) - 2, 1)))
            shift = t_end + max(float(lt[-1]), 0.1) - tr.t_s[0]
        lo = tr.light_on.copy()
        if t_end is not None:
            lo[0] = False  # arriving at a stroke's first point along the transit leg: light off
        ts.append(tr.t_s + shift)
        ps.append(tr.pos_enu_m)
        ls.append(lo)
        cs.append(tr.color_rgb)
        t_end = float(ts[-1][-1])
    return Trajectory(np.concatenate(ts), np.concatenate(ps), np.concatenate(ls),
                      np.concatenate(cs))


def cut_by_length(traj: Trajectory, n_pieces: int) -> list[Trajectory]:
    """Cut a trajectory into `n_pieces` of equal arc length, each re-timed to start at t = 0.

    Cut points are interpolated in position and time; a piece keeps the original timing, so
    together the pieces draw the stroke `n_pieces` times faster.
    """
    if n_pieces < 1:
        raise PlanError(f"cut: n_pieces must be >= 1, got {n_pieces}")
    if n_pieces == 1:
        return [shift_time(traj, -float(traj.t_s[0]))]
    p, t = traj.pos_enu_m, traj.t_s
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))])
    total = s[-1]
    if total <= 0:
        raise PlanError("cut: cannot split a trajectory of zero length")
    cuts = np.linspace(0.0, total, n_pieces + 1)
    out = []
    for j in range(n_pieces):
        a, b = cuts[j], cuts[j + 1]
        inner = np.flatnonzero((s > a) & (s < b))
        # index of the sample that ends the segment containing arc length x
        ia = min(int(np.searchsorted(s, a, side="right")), len(s) - 1)
        ib = min(int(np.searchsorted(s, b, side="left")), len(s) - 1)
        pa = np.array([np.interp(a, s, p[:, d]) for d in range(3)])
        pb = np.array([np.interp(b, s, p[:, d]) for d in range(3)])
        ta, tb = _time_at(s, t, a, "right"), _time_at(s, t, b, "left")
        tt = np.concatenate([[ta], t[inner], [tb]])
        pp = np.vstack([pa, p[inner], pb])
        lo = np.concatenate([[traj.light_on[ia]], traj.light_on[inner], [traj.light_on[ib]]])
        col = np.vstack([traj.color_rgb[ia], traj.color_rgb[inner], traj.color_rgb[ib]])
        keep = np.concatenate([[True], np.diff(tt) > 1e-9])
        out.append(Trajectory(tt[keep] - ta, pp[keep], lo[keep], col[keep]))
    return out


def _time_at(s: np.ndarray, t: np.ndarray, x: float, side: str) -> float:
    """Time at arc length x; on a stationary stretch (repeated s) the first or last time."""
    if side == "right":
        i = int(np.searchsorted(s, x, side="right")) - 1  # last sample with s <= x
    else:
        i = int(np.searchsorted(s, x, side="left"))  # first sample with s >= x
    i = min(max(i, 0), len(s) - 1)
    if s[i] == x:
        return float(t[i])
    j = i + 1 if side == "right" else i - 1
    j = min(max(j, 0), len(s) - 1)
    lo, hi = sorted((i, j))
    if s[hi] == s[lo]:
        return float(t[lo])
    return float(t[lo] + (x - s[lo]) / (s[hi] - s[lo]) * (t[hi] - t[lo]))


def balance_by_length(lengths_m: list[float], n_bins: int) -> list[list[int]]:
    """Distribute items over `n_bins` so the largest total length is small (LPT rule).

    Items are taken longest first and given to the least loaded bin (ties: the bin with
    fewest items, then the lowest); each bin keeps its items in their original order.
    Deterministic.
    """
    if n_bins < 1:
        raise PlanError(f"balance: n_bins must be >= 1, got {n_bins}")
    heap = [(0.0, 0, b) for b in range(n_bins)]  # (load, item count, bin): fewest items on ties
    bins: list[list[int]] = [[] for _ in range(n_bins)]
    for i in sorted(range(len(lengths_m)), key=lambda k: (-lengths_m[k], k)):
        load, count, b = heapq.heappop(heap)
        bins[b].append(i)
        heapq.heappush(heap, (load + float(lengths_m[i]), count + 1, b))
    return [sorted(b) for b in bins]


def pieces_per_stroke(lengths_m: list[float], n_pieces: int) -> list[int]:
    """How many pieces each stroke is cut into: >= 1 each, `n_pieces` in all.

    Each further piece goes to the stroke whose pieces are currently the longest, which makes the
    longest piece (the slowest drone) as short as possible.
    """
    k = len(lengths_m)
    if n_pieces < k:
        raise PlanError(f"split: {n_pieces} pieces for {k} strokes")
    counts = [1] * k
    heap = [(-float(length), i) for i, length in enumerate(lengths_m)]
    heapq.heapify(heap)
    for _ in range(n_pieces - k):
        _, i = heapq.heappop(heap)
        counts[i] += 1
        heapq.heappush(heap, (-float(lengths_m[i]) / counts[i], i))
    return counts


def share_work(
    trajs: list[Trajectory],
    n_vehicles: int,
    share: str,
    offsets_enu_m: np.ndarray | None = None,
    transit_speed_m_s: float = 2.0,
    retime: Callable[[np.ndarray], np.ndarray] | None = None,
    transit_acc_m_s2: float = 1.0,
) -> list[Trajectory]:
    """One work trajectory per drone (see the module docstring), each starting at t = 0.

    For ``copy`` `offsets_enu_m` (n_vehicles, 3) gives each copy's slot offset (required when
    n_vehicles > 1). For ``split`` the offsets are not used: the drones draw one shared drawing;
    `retime` (positions (M, 3) → times (M,) from 0) re-times each cut piece, e.g. rest-to-rest
    with the pipeline's timing, since a cut falls where the stroke was flown at speed.
    """
    if share not in SHARES:
        raise PlanError(f"share: unknown mode {share!r} (expected one of {SHARES})")
    if n_vehicles < 1:
        raise PlanError(f"share: n_vehicles must be >= 1, got {n_vehicles}")
    if not trajs:
        raise PlanError("share: the drawing has no trajectories")
    if share == "copy":
        whole = chain(list(trajs), transit_speed_m_s, transit_acc_m_s2)
        if offsets_enu_m is None:
            if n_vehicles > 1:
                raise PlanError("share copy: formation offsets are required for several drones")
            offsets_enu_m = np.zeros((1, 3))
        off = np.asarray(offsets_enu_m, dtype=float)
        if off.shape != (n_vehicles, 3):
            raise PlanError(f"share copy: offsets must be ({n_vehicles}, 3), got {off.shape}")
        return [offset_trajectory(whole, o) for o in off]
    lengths = [tr.length_m for tr in trajs]
    if len(trajs) >= n_vehicles:
        bins = balance_by_length(lengths, n_vehicles)
        return [chain([trajs[i] for i in b], transit_speed_m_s, transit_acc_m_s2) for b in bins]
    counts = pieces_per_stroke(lengths, n_vehicles)
    work: list[Trajectory] = []
    for tr, c in zip(trajs, counts, strict=True):
        pieces = cut_by_length(tr, c) if c > 1 else [shift_time(tr, -float(tr.t_s[0]))]
        if retime is not None and c > 1:
            pieces = [_retimed(pc, retime) for pc in pieces]
        work.extend(pieces)
    return work


def _retimed(tr: Trajectory, retime: Callable[[np.ndarray], np.ndarray]) -> Trajectory:
    """Re-time a piece; consecutive repeated points (a hold) are dropped first."""
    keep = np.concatenate([[True], np.linalg.norm(np.diff(tr.pos_enu_m, axis=0), axis=1) > 1e-9])
    tr = Trajectory(tr.t_s[keep], tr.pos_enu_m[keep], tr.light_on[keep], tr.color_rgb[keep])
    t = np.asarray(retime(tr.pos_enu_m), dtype=float)
    if t.shape != (len(tr),) or not np.all(np.diff(t) > 0):
        raise PlanError(f"split: retime gave times of shape {t.shape}, not strictly increasing")
    return Trajectory(t - t[0], tr.pos_enu_m, tr.light_on, tr.color_rgb)
