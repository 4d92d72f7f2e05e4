"""Potential-field deconfliction of a swarm on a common time grid, streamed over time.

Each drone i follows a reference r_i(t) (its undisturbed, timed trajectory). The planner integrates
only the drone's *deviation* from it, δ_i = x_i − r_i, so that a drone that never meets anything
keeps δ_i = 0 exactly and flies its reference bit for bit. The deviation obeys

    δ̈ = sat(−k_p δ − k_d δ̇, a_att)              saturated attraction to the moving reference point
        + Σ_j repulsion(x_i − x_j, v_i − v_j)      drones within the influence radius
        + Σ_o repulsion(obstacle o)                 obstacles (signed distance fields)
        + escape                                    seeded push out of a local minimum

with |δ̈| ≤ max_accel_m_s2, |δ̇| ≤ max_dev_speed_m_s and, once deviated, the drone's total speed
|ṙ + δ̇| ≤ max_speed_m_s. Integration is semi-implicit Euler with `substeps` per grid step.

Repulsion between two drones at distance d closing at speed c ≥ 0 starts at the activation
distance d_act = min_separation + buffer + c·reaction_time + c² / (2·a_brake), where
a_brake = 2·(max_accel − max_attraction) is what two drones braking against their attraction
achieve together; it grows linearly to `repulsion_m_s2` at the minimum separation (and beyond it
inside), plus a damping term on the closing speed. Drones flying side by side at constant distance
(c = 0) further apart than min_separation + buffer do not disturb each other, so a formation is
not distorted. Its direction is the line between the drones plus a `swirl` share sideways. While
two drones close in, it is to the right (ẑ × u): meeting head-on both keep right, which breaks
the symmetric dead-lock of plain potential fields. Once the encounter is quasi-static (a drone
held up behind another, closing < 0.3 m/s), it is toward the side on which the drone's way back
to its reference point passes the other one, so the push helps it round instead of letting it
settle where attraction and repulsion balance. Obstacles repel
the same way from `obstacle_clearance_m`, and a drone that still ends a substep inside an
obstacle's clearance is projected back out of it (a hard constraint).

A drone is stuck in a local minimum when a repulsion is active, its deviation exceeds
`stuck_deviation_m` and it barely moves (`stuck_speed_m_s`): it then gets a sideways push
(horizontal, perpendicular to the way back to its reference point, left or right drawn from a
seeded numpy Generator, so deterministic for a given seed) held for `escape_hold_s`, which walks
it around whatever blocks it.

Deviations that decayed below 1 mm (and 1 cm/s) with no repulsion active are snapped back to
exactly zero, so strokes are returned unchanged after an encounter.

Scale: neighbours come from a k-d tree (`scipy.spatial.cKDTree.query_pairs`) rebuilt every
substep, so a step costs O(N log N + pairs); forces are accumulated with `np.bincount`. The
reference is pulled one grid step at a time from a callable and only non-zero deviations are
stored, so memory grows with the number of deviated samples, never with N². `dense_pairs` is the
naive O(N²) neighbour search, kept as a cross-check in the tests (`bench/bench_deconflict.py`
measures the k-d tree against scipy's `pdist` instead).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from mission.errors import PlanError
from mission.obstacles import Obstacle

PairsFn = Callable[[np.ndarray, float], np.ndarray]


def kdtree_pairs(x_enu_m: np.ndarray, radius_m: float) -> np.ndarray:
    """All index pairs (i < j) closer than radius_m, as a (P, 2) int array (k-d tree)."""
    if len(x_enu_m) < 2:
        return np.empty((0, 2), dtype=np.intp)
    return cKDTree(x_enu_m).query_pairs(radius_m, output_type="ndarray")


def dense_pairs(x_enu_m: np.ndarray, radius_m: float) -> np.ndarray:
    """The same pairs by the naive all-pairs distance matrix: O(N²) time and memory."""
    diff = x_enu_m[:, None, :] - x_enu_m[None, :, :]
    d2 = np.einsum("ijk,ijk->ij", diff, diff)
    i, j = np.nonzero(np.triu(d2 <= radius_m * radius_m, k=1))
    return np.column_stack([i, j]).astype(np.intp)


@dataclass(frozen=True)
class DeconflictConfig:
    """Gains and limits of the potential field (SI units, see the module docstring).

    The defaults keep a deviated drone within the pipeline's default safety limits (5 m/s,
    3 m/s²) when its reference uses up to 1.5 m/s² itself: the correction adds at most 1.5 m/s².
    """

    min_separation_m: float = 1.5
    buffer_m: float = 0.5
    obstacle_clearance_m: float = 0.75
    reaction_time_s: float = 0.5
    max_accel_m_s2: float = 1.5
    max_speed_m_s: float = 5.0
    max_dev_speed_m_s: float = 2.5
    attraction_gain_1_s2: float = 1.0
    attraction_damping_1_s: float = 2.0
    max_attraction_m_s2: float = 0.6
    repulsion_m_s2: float = 3.0
    closing_damping_1_s: float = 3.0
    swirl: float = 0.6
    escape_m_s2: float = 1.0
    escape_hold_s: float = 2.0
    stuck_deviation_m: float = 0.5
    stuck_speed_m_s: float = 0.15
    substeps: int = 2
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("min_separation_m", "max_accel_m_s2", "max_speed_m_s", "max_dev_speed_m_s",
                     "reaction_time_s", "repulsion_m_s2"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise PlanError(f"deconflict: {name} must be finite and > 0, got {v!r}")
        for name in ("buffer_m", "obstacle_clearance_m", "swirl", "escape_m_s2",
                     "attraction_gain_1_s2", "attraction_damping_1_s", "closing_damping_1_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise PlanError(f"deconflict: {name} must be finite and >= 0, got {v!r}")
        if not 0 < self.max_attraction_m_s2 < self.max_accel_m_s2:
            raise PlanError("deconflict: need 0 < max_attraction_m_s2 < max_accel_m_s2")
        if self.substeps < 1:
            raise PlanError(f"deconflict: substeps must be >= 1, got {self.substeps}")

    @property
    def brake_m_s2(self) -> float:
        return 2.0 * (self.max_accel_m_s2 - self.max_attraction_m_s2)

    def activation_m(self, base_m: float, closing_m_s: np.ndarray | float) -> np.ndarray:
        c = np.maximum(closing_m_s, 0.0)
        return base_m + self.buffer_m + c * self.reaction_time_s + c * c / (2.0 * self.brake_m_s2)


@dataclass(frozen=True)
class Deviations:
    """The planner's result: sparse deviations from the reference on the grid `t_s`.

    steps[k] = (indices (m,), deviation_enu_m (m, 3)) for the drones whose deviation at t_s[k]
    is non-zero; every other drone is exactly on its reference then.
    """

    t_s: np.ndarray
    n_vehicles: int
    steps: tuple[tuple[np.ndarray, np.ndarray], ...]
    max_deviation_m: np.ndarray

    def at(self, k: int) -> np.ndarray:
        """Dense (N, 3) deviation at grid step k."""
        out = np.zeros((self.n_vehicles, 3))
        idx, dev = self.steps[k]
        out[idx] = dev
        return out

    def dense(self) -> np.ndarray:
        """(T, N, 3) deviations (memory T·N·3 floats: for conversion at the edges)."""
        out = np.zeros((len(self.t_s), self.n_vehicles, 3))
        for k, (idx, dev) in enumerate(self.steps):
            out[k, idx] = dev
        return out

    @property
    def deviated_samples(self) -> int:
        return int(sum(len(idx) for idx, _ in self.steps))


def _clip_norm(v: np.ndarray, limit: float) -> np.ndarray:
    n = np.linalg.norm(v, axis=1, keepdims=True)
    return np.where(n > limit, v * (limit / np.maximum(n, 1e-12)), v)


def _right_of(u: np.ndarray) -> np.ndarray:
    """ẑ × u (horizontal, a quarter turn to the left of u, i.e. to the right of the mover −u)."""
    return np.column_stack([-u[:, 1], u[:, 0], np.zeros(len(u))])


def _around(u: np.ndarray, back: np.ndarray, closing: np.ndarray) -> np.ndarray:
    """The sideways direction (unit, ⟂ u) to pass an obstacle at −u on the way back.

    `back` is the way back to the reference point (−δ): its part perpendicular to the repulsion
    direction u says which way round is shorter. That rule applies once the encounter is
    quasi-static (closing speed below 0.3 m/s: a drone held up behind another); while closing
    in, and where the perpendicular part is negligible, the rule is keep right.
    """
    t = back - np.einsum("ij,ij->i", back, u)[:, None] * u
    tn = np.linalg.norm(t, axis=1)
    use = (tn > 0.05 * np.maximum(np.linalg.norm(back, axis=1), 1e-9) + 1e-6) & (closing < 0.3)
    right = _right_of(u)
    rn = np.linalg.norm(right, axis=1, keepdims=True)
    right = np.where(rn > 1e-9, right / np.maximum(rn, 1e-12), 0.0)
    return np.where(use[:, None], t / np.maximum(tn, 1e-12)[:, None], right)


class _Field:
    """One substep's forces; holds the config, obstacles, neighbour search and the RNG."""

    def __init__(self, cfg: DeconflictConfig, obstacles: tuple[Obstacle, ...], pairs_fn: PairsFn,
                 n: int) -> None:
        self.cfg = cfg
        self.obstacles = obstacles
        self.pairs_fn = pairs_fn
        self.rng = np.random.default_rng(cfg.seed)
        self.n = n
        self.active_pairs = 0
        self.escape_dir = np.zeros((n, 3))
        self.escape_left_s = np.zeros(n)

    def repulsion(self, x: np.ndarray, v: np.ndarray, delta: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray]:
        cfg, n = self.cfg, self.n
        acc = np.zeros((n, 3))
        active = np.zeros(n, dtype=bool)
        vmax = float(np.max(np.linalg.norm(v, axis=1))) if n else 0.0
        radius = float(cfg.activation_m(cfg.min_separation_m, 2.0 * vmax))
        pairs = self.pairs_fn(x, radius)
        if len(pairs):
            i, j = pairs[:, 0], pairs[:, 1]
            dvec = x[i] - x[j]
            d = np.linalg.norm(dvec, axis=1)
            zero = d < 1e-9
            if np.any(zero):  # coincident drones: a seeded random direction
                r = self.rng.standard_normal((int(zero.sum()), 3))
                dvec[zero] = r
                d[zero] = 1e-9
            u = dvec / np.linalg.norm(dvec, axis=1, keepdims=True)
            closing = -np.einsum("ij,ij->i", v[i] - v[j], u)
            d_act = cfg.activation_m(cfg.min_separation_m, closing)
            on = d < d_act
            self.active_pairs += int(on.sum())
            if np.any(on):
                i, j, u, d, d_act, closing = i[on], j[on], u[on], d[on], d_act[on], closing[on]
                w = (d_act - d) / (d_act - cfg.min_separation_m)
                mag = cfg.repulsion_m_s2 * w + cfg.closing_damping_1_s * np.maximum(closing, 0.0)
                fi = mag[:, None] * (u + cfg.swirl * _around(u, -delta[i], closing))
                fj = mag[:, None] * (-u + cfg.swirl * _around(-u, -delta[j], closing))
                for k in range(3):
                    acc[:, k] += np.bincount(i, fi[:, k], n) + np.bincount(j, fj[:, k], n)
                active[i] = True
                active[j] = True
        for ob in self.obstacles:
            d, nrm = ob.distance_and_normal(x)
            approach = -np.einsum("ij,ij->i", v, nrm)
            d_act = cfg.activation_m(cfg.obstacle_clearance_m, approach)
            on = d < d_act
            if np.any(on):
                w = (d_act[on] - d[on]) / (d_act[on] - cfg.obstacle_clearance_m)
                mag = cfg.repulsion_m_s2 * w + cfg.closing_damping_1_s * np.maximum(approach[on], 0)
                nn = nrm[on]
                acc[on] += mag[:, None] * (nn + cfg.swirl * _around(nn, -delta[on], approach[on]))
                active |= on
        return acc, active

    def escape(self, active: np.ndarray, delta: np.ndarray, v: np.ndarray,
               h: float) -> np.ndarray:
        """Persistent sideways pushes for stuck drones (see the module docstring)."""
        cfg = self.cfg
        out = np.zeros_like(delta)
        if cfg.escape_m_s2 <= 0:
            return out
        stuck = (active & (np.linalg.norm(delta, axis=1) > cfg.stuck_deviation_m)
                 & (np.linalg.norm(v, axis=1) < cfg.stuck_speed_m_s))
        new = np.flatnonzero(stuck & (self.escape_left_s <= 0))
        if len(new):
            # sideways to the way back to the reference point, left or right at random
            back = -delta[new]
            side = np.column_stack([-back[:, 1], back[:, 0], np.zeros(len(new))])
            flat = np.linalg.norm(side, axis=1) < 1e-6 * np.maximum(
                np.linalg.norm(back, axis=1), 1e-12)
            if np.any(flat):  # straight above or below its point: any horizontal direction
                a = self.rng.uniform(0.0, 2.0 * np.pi, int(flat.sum()))
                side[flat] = np.column_stack([np.cos(a), np.sin(a), np.zeros(len(a))])
            sign = self.rng.choice(np.array([-1.0, 1.0]), len(new))
            side *= (sign / np.maximum(np.linalg.norm(side, axis=1), 1e-12))[:, None]
            self.escape_dir[new] = side
            self.escape_left_s[new] = cfg.escape_hold_s
        on = (self.escape_left_s > 0) & active
        out[on] = cfg.escape_m_s2 * self.escape_dir[on]
        self.escape_left_s = np.where(active, self.escape_left_s - h, 0.0)
        return out

    def project(self, x: np.ndarray, delta: np.ndarray, ddot: np.ndarray, vref: np.ndarray) -> None:
        """Push drones that ended inside an obstacle's clearance back out (in place).

        They are pushed to clearance + 2 cm, so that the straight chord between two grid
        samples along a curved surface (sagitta L²/8R, millimetres here) stays outside too.
        """
        clearance = self.cfg.obstacle_clearance_m
        for ob in self.obstacles:
            d, nrm = ob.distance_and_normal(x)
            bad = d < clearance
            if np.any(bad):
                push = (clearance + 0.02 - d[bad])[:, None] * nrm[bad]
                delta[bad] += push
                x[bad] += push
                vin = np.einsum("ij,ij->i", vref[bad] + ddot[bad], nrm[bad])
                ddot[bad] -= np.minimum(vin, 0.0)[:, None] * nrm[bad]


def _advance(field: _Field, r0: np.ndarray, r_next: np.ndarray, dt: float, delta: np.ndarray,
             ddot: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """One grid step r0 → r_next of `dt` s in `cfg.substeps` substeps; the new (delta, ddot)."""
    cfg = field.cfg
    h = dt / cfg.substeps
    vref = (r_next - r0) / dt
    for s in range(cfg.substeps):
        x = r0 + (s / cfg.substeps) * (r_next - r0) + delta
        v = vref + ddot
        acc, active = field.repulsion(x, v, delta)
        att = -cfg.attraction_gain_1_s2 * delta - cfg.attraction_damping_1_s * ddot
        acc += _clip_norm(att, cfg.max_attraction_m_s2)
        acc += field.escape(active, delta, v, h)
        acc = _clip_norm(acc, cfg.max_accel_m_s2)
        ddot = _clip_norm(ddot + acc * h, cfg.max_dev_speed_m_s)
        moved = np.any(ddot != 0, axis=1) | np.any(delta != 0, axis=1)
        if np.any(moved):
            vt = _clip_norm(vref[moved] + ddot[moved], cfg.max_speed_m_s)
            ddot[moved] = vt - vref[moved]
        delta = delta + ddot * h
        x_end = r0 + ((s + 1) / cfg.substeps) * (r_next - r0) + delta
        field.project(x_end, delta, ddot, vref)
        small = (~active & (np.linalg.norm(delta, axis=1) < 1e-3)
                 & (np.linalg.norm(ddot, axis=1) < 1e-2))
        delta[small] = 0.0
        ddot[small] = 0.0
    return delta, ddot


def deconflict(
    t_s: np.ndarray,
    reference_at: Callable[[int], np.ndarray],
    n_vehicles: int,
    cfg: DeconflictConfig,
    obstacles: tuple[Obstacle, ...] = (),
    pairs_fn: PairsFn = kdtree_pairs,
    settle_s: float = 0.0,
) -> Deviations:
    """Run the potential field over the grid `t_s` (T,), strictly increasing seconds.

    reference_at(k) returns the (n_vehicles, 3) reference positions (ENU metres) at t_s[k]; it is
    called once per k, in order, so it may compute them on the fly.
    settle_s: after the last step, keep stepping (the drones holding their last reference point,
    as PX4 holds at mission end) for up to this long until every deviation is back to zero; the
    result's `t_s` then extends past the input grid by those steps.
    """
    t = np.asarray(t_s, dtype=float)
    if t.ndim != 1 or len(t) < 1 or not np.all(np.diff(t) > 0):
        raise PlanError("deconflict: t_s must be a non-empty, strictly increasing 1-D array")
    n = int(n_vehicles)
    field = _Field(cfg, tuple(obstacles), pairs_fn, n)
    delta = np.zeros((n, 3))
    ddot = np.zeros((n, 3))
    maxdev = np.zeros(n)
    empty = (np.empty(0, dtype=np.int32), np.empty((0, 3)))
    steps: list[tuple[np.ndarray, np.ndarray]] = [empty]
    r_next = _ref(reference_at, 0, n)
    dt_last = float(t[-1] - t[-2]) if len(t) > 1 else 0.1
    n_settle = math.ceil(settle_s / dt_last - 1e-9) if settle_s > 0 else 0
    times = list(t)
    k = -1
    while True:
        k += 1
        if k < len(t) - 1:
            r0, r_next = r_next, _ref(reference_at, k + 1, n)
            dt = t[k + 1] - t[k]
        elif k < len(t) - 1 + n_settle and np.any(delta != 0):
            r0 = r_next
            dt = dt_last
            times.append(times[-1] + dt)
        else:
            break
        delta, ddot = _advance(field, r0, r_next, dt, delta, ddot)
        nz = np.flatnonzero(np.any(delta != 0, axis=1))
        dev = delta[nz].copy()
        if len(nz):
            maxdev[nz] = np.maximum(maxdev[nz], np.linalg.norm(dev, axis=1))
        steps.append((nz.astype(np.int32), dev))
    maxdev.setflags(write=False)
    return Deviations(np.asarray(times), n, tuple(steps), maxdev)


def _ref(reference_at: Callable[[int], np.ndarray], k: int, n: int) -> np.ndarray:
    r = np.asarray(reference_at(k), dtype=float)
    if r.shape != (n, 3):
        raise PlanError(f"deconflict: reference at step {k} has shape {r.shape}, expected ({n}, 3)")
    if not np.all(np.isfinite(r)):
        raise PlanError(f"deconflict: reference at step {k} is not finite")
    return r
