"""Swarm plans at drone-show scale (thousands of vehicles): families of translated copies.

With ``--share copy`` every vehicle flies the same drawing shifted by its formation slot, climbs
vertically above its home, flies a straight rest-to-rest leg to its slot, paints, and flies a leg
to its landing spot. When the ground layout matches the sky layout (the default ground grid under
a horizontal grid of copies, or any homes that are the slots moved by one vector) the legs are
the same vector for many vehicles, and those vehicles' whole flights are exact translations of
one template. `plan_show` groups the vehicles into such *families* (legs equal to 1 µm) and works
per family, not per vehicle:

1. cheap layout checks first (`check_layout`): slots, take-off columns and landing columns at
   least the minimum separation apart (k-d tree, O(N log N));
2. assignment homes → slot starts with `mission.assignment.assign` (dense Hungarian up to 1,000
   vehicles, beyond that an ε-scaling auction on a sparse candidate graph, `mission.auction`);
   each vehicle lands on its own home (as on a show's pads:
   the flights of a family stay translations), or, with `landing_enu_m`, slot ends → landing
   spots are assigned the same way;
3. families, each with one template trajectory (`swarm._with_transit`), the common start time
   being the slowest family's arrival;
4. verification, independent of the planner, on the full flight:
   - inside a family the distance of two members is constant in time (|o_i − o_j|), so the
     family's minimum is the smallest distance between its offsets: exact, for all time;
   - take-off and landing are simultaneous vertical moves in each vehicle's own column (every
     mission holds at its first waypoint above its home until the synchronized start): the
     columns' horizontal distances bound every distance during them;
   - with more than one family, or obstacles, the whole swarm is checked on the 10 Hz grid with
     `mission.separation.check_separation_grid` (exact between samples), positions produced in
     time chunks (`ChunkedPositions`), never a dense time × vehicles × 3 array;
5. when that verification fails, the potential field (`mission.deconflict`, streamed) corrects
   the flights; deviated vehicles leave their family (a family of one each) and the swarm is
   verified again; a failed plan raises `SeparationError`, it is never returned.

The field runs only when the undisturbed flights fail the check: the check is the safety
criterion, and on a formation already apart the field would only distort it.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np
from scipy.spatial import cKDTree

from mission.assignment import assign, chain, offset_trajectory, transit_leg
from mission.deconflict import deconflict
from mission.errors import PlanError, SeparationError
from mission.model import Trajectory
from mission.separation import (
    SeparationReport,
    check_separation_grid,
    raise_if_violated,
    resample_on_grid,
)
from mission.swarm import SwarmConfig, _compose, _with_transit, copy_offsets

#: Progress callback: (stage, done, total).
Progress = Callable[[str, int, int], None]
FAMILY_TOLERANCE_M = 1e-6
CHUNK_STEPS = 64


def _no_progress(stage: str, done: int, total: int) -> None:
    return None


@dataclass(frozen=True)
class Family:
    """Vehicles flying one template: member j flies `template` + `offsets_enu_m[j]`.

    members: (k,) vehicle indices (id = index + 1), ascending; offsets_enu_m[0] = 0.
    """

    template: Trajectory
    members: np.ndarray
    offsets_enu_m: np.ndarray

    def trajectory(self, j: int) -> Trajectory:
        if j == 0:
            return self.template
        return offset_trajectory(self.template, self.offsets_enu_m[j])


@dataclass(frozen=True)
class ShowPlan:
    """A verified show-scale plan. `families` cover every vehicle exactly once."""

    families: tuple[Family, ...]
    n_vehicles: int
    work_index: np.ndarray
    max_deviation_m: np.ndarray
    report: SeparationReport
    min_separation_limit_m: float
    layout: dict
    extra: dict = field(default_factory=dict)

    def family_of(self) -> tuple[np.ndarray, np.ndarray]:
        """(family index, member index) per vehicle."""
        fam = np.empty(self.n_vehicles, dtype=int)
        mem = np.empty(self.n_vehicles, dtype=int)
        for g, f in enumerate(self.families):
            fam[f.members] = g
            mem[f.members] = np.arange(len(f.members))
        return fam, mem

    def trajectories(self) -> list[Trajectory]:
        fam, mem = self.family_of()
        return [self.families[g].trajectory(j) for g, j in zip(fam, mem, strict=True)]


def _min_pair(points: np.ndarray) -> tuple[float, int, int]:
    """Smallest distance between two rows and their indices (inf, -1, -1 for < 2 rows)."""
    if len(points) < 2:
        return math.inf, -1, -1
    d, j = cKDTree(points).query(points, k=2)
    i = int(np.argmin(d[:, 1]))
    return float(d[i, 1]), i, int(j[i, 1])


def check_layout(slots_enu_m: np.ndarray, homes_enu_m: np.ndarray, lands_enu_m: np.ndarray,
                 min_separation_m: float) -> dict:
    """Slots (3-D), take-off columns and landing columns (horizontal) at least the minimum apart;
    SeparationError(check="layout") naming the two slots / vehicles otherwise."""
    out = {}
    for name, pts in (("slots", slots_enu_m), ("takeoff_columns", homes_enu_m[:, :2]),
                      ("landing_columns", lands_enu_m[:, :2])):
        d, i, j = _min_pair(np.asarray(pts, dtype=float))
        if d < min_separation_m:
            what = "formation slots" if name == "slots" else f"{name.replace('_', ' ')} of vehicles"
            raise SeparationError(
                f"layout: {what} {i + 1} and {j + 1} are {d:.3f} m apart (minimum "
                f"{min_separation_m} m)", check="layout", vehicle_id=i + 1, value=d,
                limit=min_separation_m)
        out[f"min_{name}_separation_m"] = None if not math.isfinite(d) else round(d, 4)
    return out


def _family_keys(starts: np.ndarray, ends: np.ndarray, homes: np.ndarray,
                 lands: np.ndarray) -> np.ndarray:
    """(N,) family label: vehicles whose home → start and end → landing vectors (so climb, legs
    and descent) agree to 1 µm."""
    key = np.column_stack([starts - homes, lands - ends])
    q = np.round(key / FAMILY_TOLERANCE_M).astype(np.int64)
    _, inverse = np.unique(q, axis=0, return_inverse=True)
    return inverse.ravel()


def plan_show(trajectories: list[Trajectory], n_vehicles: int, homes_enu_m: np.ndarray,
              cfg: SwarmConfig, progress: Progress = _no_progress,
              home_of_slot: bool = False) -> ShowPlan:
    """Plan and verify a copy-shared swarm of `n_vehicles` (see the module docstring).
    home_of_slot: homes_enu_m[i] is slot i's own pad (`show_pipeline.pad_homes`): no assignment."""
    n = int(n_vehicles)
    if cfg.share != "copy":
        raise PlanError("show-scale planning shares the drawing by copy only")
    homes = np.asarray(homes_enu_m, dtype=float)
    if homes.shape != (n, 3) or not np.all(np.isfinite(homes)):
        raise PlanError(f"swarm: homes_enu_m must be finite ({n}, 3), got {homes.shape}")
    lands = homes if cfg.landing_enu_m is None else np.asarray(cfg.landing_enu_m, dtype=float)
    if lands.ndim != 2 or lands.shape[1] != 3 or lands.shape[0] < n:
        raise PlanError(f"swarm: landing_enu_m must be (>= {n}, 3), got {lands.shape}")
    whole = chain(list(trajectories), cfg.transit_speed_m_s, cfg.transit_acc_m_s2)
    offsets = copy_offsets(cfg, n)
    progress("layout", 0, 1)
    layout = check_layout(offsets, homes, lands, cfg.min_separation_m)
    progress("layout", 1, 1)

    progress("assignment", 0, 2)
    starts = whole.pos_enu_m[0] + offsets
    order = np.arange(n) if home_of_slot else assign(homes, starts)
    progress("assignment", 1, 2)
    ends = whole.pos_enu_m[-1] + offsets[order]
    # landing on its own home keeps a family's flights translations (and a show's pads)
    land_of = np.arange(n) if cfg.landing_enu_m is None else assign(ends, lands)
    progress("assignment", 2, 2)
    lands_v = lands[land_of]
    above = np.column_stack([homes[:, :2], starts[order, 2]])
    label = _family_keys(starts[order], ends, homes, lands_v)
    groups = [np.flatnonzero(label == g) for g in range(int(label.max()) + 1)]
    groups.sort(key=lambda m: int(m[0]))
    t_start = max(float(transit_leg(above[m[0]], starts[order[m[0]]], cfg.transit_speed_m_s,
                                    cfg.transit_acc_m_s2)[0][-1]) for m in groups)
    t_start = math.ceil(t_start / cfg.dt_s - 1e-9) * cfg.dt_s
    families = []
    for k, m in enumerate(groups):
        rep = int(m[0])
        work = offset_trajectory(whole, offsets[order[rep]])
        tpl = _with_transit(work, homes[rep], lands_v[rep], t_start, cfg.transit_speed_m_s,
                            cfg.transit_acc_m_s2)
        families.append(Family(tpl, m, starts[order[m]] - starts[order[rep]]))
        progress("families", k + 1, len(groups))
    plan = ShowPlan(tuple(families), n, order, np.zeros(n), _unverified(), cfg.min_separation_m,
                    layout, {"families": len(families), "t_start_s": t_start})
    return verify_or_repair(plan, homes, lands_v, cfg, progress)


def _unverified() -> SeparationReport:
    return SeparationReport(math.nan, None, None, math.inf, None, None, 0.0)


def verify_show(plan: ShowPlan, cfg: SwarmConfig, progress: Progress = _no_progress,
                raise_on_violation: bool = True) -> tuple[SeparationReport, str]:
    """The independent check of the module docstring; returns (report, method)."""
    if len(plan.families) == 1 and not cfg.obstacles:
        f = plan.families[0]
        progress("verification", 0, 1)
        d, i, j = _min_pair(f.offsets_enu_m)
        _, e = resample_on_grid(f.template, f.template.t_s)
        pair = None if i < 0 else (int(f.members[i]) + 1, int(f.members[j]) + 1)
        rep = SeparationReport(d, pair, float(f.template.t_s[0]) if pair else None, math.inf,
                               None, None, e)
        progress("verification", 1, 1)
        if raise_on_violation and pair is not None and d < cfg.min_separation_m:
            raise SeparationError(
                f"separation: vehicles {pair[0]} and {pair[1]} are {d:.3f} m apart the whole "
                f"flight (minimum {cfg.min_separation_m} m)", check="separation",
                vehicle_id=pair[0], t_s=rep.worst_t_s, value=d, limit=cfg.min_separation_m)
        return rep, "translation"
    intra = min(((*_min_pair(f.offsets_enu_m), f) for f in plan.families), key=lambda r: r[0])
    near, bound = (set(), (math.inf, None, None)) if cfg.obstacles else _close_families(
        plan, cfg.min_separation_m, cfg.dt_s, progress)
    if not cfg.obstacles and not near:
        d, i, j, f = intra
        pair = None if i < 0 else (int(f.members[i]) + 1, int(f.members[j]) + 1)
        t_pair = float(f.template.t_s[0]) if pair else None
        if bound[0] < d:  # the boxes' lower bound is the smaller: report it
            d, pair, t_pair = bound
        rep = SeparationReport(d, pair, t_pair, math.inf, None, None, 0.0)
        if raise_on_violation:
            raise_if_violated(rep, cfg.min_separation_m, 0.0)
        return rep, "families"
    keep = set(range(len(plan.families))) if cfg.obstacles else near
    sub = _subset(plan, keep)
    pos = ChunkedPositions(sub, cfg.dt_s, progress)
    ids = [int(v) + 1 for v in _vehicle_order(plan, keep)]
    rep = check_separation_grid(pos.t_s, pos.at, sub.n_vehicles, cfg.min_separation_m,
                                cfg.obstacles, cfg.clearance_m, resample_error_m=pos.error_m,
                                vehicle_ids=ids, raise_on_violation=False)
    if not cfg.obstacles and intra[0] < rep.min_separation_m:
        d, i, j, f = intra
        rep = replace(rep, min_separation_m=d, worst_t_s=float(f.template.t_s[0]),
                      worst_pair=(int(f.members[i]) + 1, int(f.members[j]) + 1))
    if bound[0] < rep.min_separation_m:
        rep = replace(rep, min_separation_m=bound[0], worst_pair=bound[1], worst_t_s=bound[2])
    if raise_on_violation:
        raise_if_violated(rep, cfg.min_separation_m, cfg.clearance_m, cfg.obstacles)
    return rep, "grid"


def _boxes(plan: ShowPlan, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per family and grid time: the members' bounding box (lo, hi: (T, F, 3)) and the largest
    gap (F,) between a template and its grid path."""
    lo = np.empty((len(t), len(plan.families), 3))
    hi = np.empty_like(lo)
    err = np.empty(len(plan.families))
    for g, f in enumerate(plan.families):
        p, err[g] = resample_on_grid(f.template, t)
        lo[:, g] = p + f.offsets_enu_m.min(axis=0)
        hi[:, g] = p + f.offsets_enu_m.max(axis=0)
    return lo, hi, err


def _close_families(plan: ShowPlan, limit_m: float, dt_s: float,
                    progress: Progress = _no_progress
                    ) -> tuple[set[int], tuple[float, tuple[int, int] | None, float | None]]:
    """Families that may come within `limit_m` of another family at some time, and the smallest
    lower bound (value, (vehicle id, vehicle id), t_s) over the other pairs: those are proven
    apart by their bounding boxes (box distance at each grid step, less their relative travel
    over the step and both grid gaps: a lower bound between the steps too)."""
    best: tuple[float, tuple[int, int] | None, float | None] = (math.inf, None, None)
    if len(plan.families) < 2:
        return set(), best
    t0 = min(float(f.template.t_s[0]) for f in plan.families)
    t1 = max(float(f.template.t_s[-1]) for f in plan.families)
    t = t0 + dt_s * np.arange(max(math.ceil((t1 - t0) / dt_s - 1e-9), 0) + 1)
    lo, hi, err = _boxes(plan, t)
    step = np.zeros_like(lo)
    step[:-1] = np.diff(lo, axis=0)
    slack = err[:, None] + err[None, :]
    close: set[int] = set()
    for k in range(len(t)):
        a_lo, a_hi = lo[k][:, None], hi[k][:, None]
        gap = np.maximum(0.0, np.maximum(a_lo - hi[k][None], lo[k][None] - a_hi))
        # the box distance depends on the two boxes' relative position only, which moves along
        # a straight segment over the step: it drops by at most that segment's length
        rel = np.linalg.norm(step[k][:, None] - step[k][None], axis=2)
        d = np.linalg.norm(gap, axis=2) - rel - slack
        np.fill_diagonal(d, np.inf)
        a, b = np.nonzero(d < limit_m)
        close.update(a.tolist())
        close.update(b.tolist())
        d[list(close), :] = np.inf
        d[:, list(close)] = np.inf
        g, h = np.unravel_index(int(np.argmin(d)), d.shape)
        if d[g, h] < best[0]:
            pair = (int(plan.families[g].members[0]) + 1, int(plan.families[h].members[0]) + 1)
            best = (float(d[g, h]), tuple(sorted(pair)), float(t[k]))
        if k % 100 == 0 or k == len(t) - 1:
            progress("verification", k + 1, len(t))
    return close, best


def _vehicle_order(plan: ShowPlan, keep: set[int]) -> np.ndarray:
    """The original indices of the vehicles of families `keep`, ascending (= `_subset`'s)."""
    return np.sort(np.concatenate([plan.families[g].members for g in sorted(keep)]))


def _subset(plan: ShowPlan, keep: set[int]) -> ShowPlan:
    """The families `keep` only, members renumbered 0..M-1 (ascending original index)."""
    fams = [plan.families[g] for g in sorted(keep)]
    order = np.sort(np.concatenate([f.members for f in fams]))
    new = {int(v): k for k, v in enumerate(order.tolist())}
    fams = [replace(f, members=np.array([new[int(v)] for v in f.members])) for f in fams]
    return replace(plan, families=tuple(fams), n_vehicles=len(order))


class ChunkedPositions:
    """All vehicles' positions on a common grid, computed `CHUNK_STEPS` steps at a time (memory
    CHUNK_STEPS × N × 3), each family interpolated once per chunk."""

    def __init__(self, plan: ShowPlan, dt_s: float, progress: Progress = _no_progress) -> None:
        t0 = min(float(f.template.t_s[0]) for f in plan.families)
        t1 = max(float(f.template.t_s[-1]) for f in plan.families)
        steps = max(math.ceil((t1 - t0) / dt_s - 1e-9), 0)
        self.t_s = t0 + dt_s * np.arange(steps + 1)
        self.plan = plan
        self.progress = progress
        self.error_m = np.zeros(plan.n_vehicles)
        for f in plan.families:
            self.error_m[f.members] = resample_on_grid(f.template, self.t_s)[1]
        self._k0 = -1
        self._chunk = np.empty((0, plan.n_vehicles, 3))

    def at(self, k: int) -> np.ndarray:
        if not self._k0 <= k < self._k0 + len(self._chunk):
            self._k0 = k
            t = self.t_s[k:k + CHUNK_STEPS]
            chunk = np.empty((len(t), self.plan.n_vehicles, 3))
            for f in self.plan.families:
                p = np.column_stack([np.interp(t, f.template.t_s, f.template.pos_enu_m[:, d])
                                     for d in range(3)])
                chunk[:, f.members, :] = p[:, None, :] + f.offsets_enu_m[None, :, :]
            self._chunk = chunk
            self.progress("verification", min(k + len(t), len(self.t_s)), len(self.t_s))
        return self._chunk[k - self._k0]


def verify_or_repair(plan: ShowPlan, homes: np.ndarray, lands: np.ndarray, cfg: SwarmConfig,
                     progress: Progress = _no_progress) -> ShowPlan:
    """Verify; on a violation run the field once, split off the deviated vehicles and verify
    again (raises SeparationError when that fails too)."""
    rep, method = verify_show(plan, cfg, progress, raise_on_violation=False)
    ok = rep.min_separation_m >= cfg.min_separation_m and (
        not cfg.obstacles or rep.min_obstacle_clearance_m >= cfg.clearance_m)
    if not ok:
        plan = _repaired(plan, cfg, progress)
        rep, method = verify_show(plan, cfg, progress)
    return replace(plan, report=rep, extra={**plan.extra, "verification": method})


def _repaired(plan: ShowPlan, cfg: SwarmConfig, progress: Progress) -> ShowPlan:
    """The potential field over the whole swarm (streamed), deviated vehicles as families of
    one (reference + deviation, `swarm._compose`)."""
    ref = ChunkedPositions(plan, cfg.dt_s)
    t = ref.t_s

    def reference_at(k: int) -> np.ndarray:
        progress("deconfliction", k + 1, len(t))
        return ref.at(k)

    devs = deconflict(t, reference_at, plan.n_vehicles, cfg.field_config(), cfg.obstacles,
                      settle_s=cfg.settle_s)
    moved = np.flatnonzero(devs.max_deviation_m > 0)
    dev = {int(v): np.zeros((len(devs.t_s), 3)) for v in moved}
    for k, (idx, d) in enumerate(devs.steps):
        for v, row in zip(idx.tolist(), d, strict=True):
            dev[v][k] = row
    fam, mem = plan.family_of()
    families = []
    for f in plan.families:
        keep = ~np.isin(f.members, moved)
        if keep.all():
            families.append(f)
            continue
        if keep.any():
            base = int(np.flatnonzero(keep)[0])
            families.append(Family(f.trajectory(base), f.members[keep],
                                   f.offsets_enu_m[keep] - f.offsets_enu_m[base]))
    for v in moved.tolist():
        tr = plan.families[fam[v]].trajectory(mem[v])
        families.append(Family(_compose(tr, devs.t_s, dev[v]), np.array([v]), np.zeros((1, 3))))
    families.sort(key=lambda f: int(f.members[0]))
    maxdev = np.asarray(devs.max_deviation_m, dtype=float).copy()
    return replace(plan, families=tuple(families), max_deviation_m=maxdev,
                   extra={**plan.extra, "deviated": len(moved),
                          "families": len(families)})
