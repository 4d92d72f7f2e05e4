"""The swarm step of the pipeline: formation → sharing → assignment → deconfliction → verification.

`plan_swarm(trajectories, n_vehicles, homes_enu_m, SwarmConfig)` is the one entry point. It

1. shares the drawing's timed trajectories among the drones (`mission.assignment.share_work`),
   with formation slot offsets for ``copy`` (`mission.formation`);
2. when homes are given, assigns work to drones optimally (home → work start) and adds the
   light-off transit legs: every drone starts above its home at its first point's altitude
   (PX4 climbs vertically there from the ground when a mission starts on the ground), flies
   straight to its start (rest to rest, `transit_speed_m_s`, `transit_acc_m_s2`), hovers until
   the slowest one has arrived, then all draw together; afterwards each flies to a landing
   spot (optimal assignment from the work ends; default the homes) at the same altitude, where
   PX4 can land;
3. runs the potential field (`mission.deconflict`) on a common `dt_s` grid;
4. rebuilds each drone's trajectory as reference + deviation: a drone that was never deviated
   gets its reference back unchanged (the same object), a deviated one keeps the reference's
   samples outside its deviated stretches and grid samples inside them;
5. verifies the result independently (`mission.separation.check_separation`); when it is below
   the minimum it re-plans reacting earlier and with another seed (`attempts`), then raises
   `SeparationError`: a failed plan is never returned.

Vehicle ids are 1..N in the order of `SwarmPlan.trajectories` (the i-th home is vehicle i + 1).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

from mission.assignment import assign, share_work, transit_leg
from mission.deconflict import DeconflictConfig, Deviations, deconflict
from mission.errors import PlanError, SeparationError
from mission.formation import FORMATION_ORDER, custom_offsets, formation_offsets
from mission.model import Trajectory
from mission.obstacles import Obstacle
from mission.separation import (
    OUTDOOR_MIN_SEPARATION_M,
    SeparationReport,
    check_separation,
)


@dataclass(frozen=True)
class SwarmConfig:
    """How to turn one drawing into a swarm plan.

    formation: a name of `FORMATION_ORDER`, or "custom" with `custom_offsets_enu_m` (k, 3).
    spacing_m: distance between neighbouring formation slots (copy sharing).
    heading_deg, formation_plane: see `mission.formation.formation_offsets`.
    retime: optional pos (M, 3) → t_s (M,) used to re-time split pieces rest-to-rest (the
    pipeline's timing); None keeps the original timing of each piece.
    share: "copy" or "split" (see `mission.assignment`).
    min_separation_m: the verified minimum distance between drones (1.5 outdoors, 0.3 indoors).
    obstacle_clearance_m: the verified minimum distance to obstacles; None → min_separation_m / 2.
    deconflict: gains and limits of the field; None → defaults scaled to min_separation_m.
    attempts: how many times to re-plan (earlier reaction, next seed) before a SeparationError
    from the independent check is raised; a conflict already present at t = 0 is raised at once.
    settle_s: how long a drone deviated at the end of its trajectory may hover to get back onto
    its last point exactly (the trajectory is extended by that time, light off).
    """

    formation: str = "grid"
    spacing_m: float = 3.0
    heading_deg: float = 0.0
    formation_plane: str = "horizontal"
    custom_offsets_enu_m: np.ndarray | None = None
    share: str = "copy"
    min_separation_m: float = OUTDOOR_MIN_SEPARATION_M
    obstacles: tuple[Obstacle, ...] = ()
    obstacle_clearance_m: float | None = None
    dt_s: float = 0.1
    transit_speed_m_s: float = 2.0
    transit_acc_m_s2: float = 1.0
    landing_enu_m: np.ndarray | None = None
    deconflict: DeconflictConfig | None = None
    settle_s: float = 40.0
    attempts: int = 3
    retime: Callable[[np.ndarray], np.ndarray] | None = None
    seed: int = 0

    def __post_init__(self) -> None:
        if self.formation not in (*FORMATION_ORDER, "custom"):
            raise PlanError(f"swarm: unknown formation {self.formation!r}")
        if self.formation == "custom" and self.custom_offsets_enu_m is None:
            raise PlanError("swarm: formation 'custom' needs custom_offsets_enu_m")
        for name in ("spacing_m", "min_separation_m", "dt_s", "transit_speed_m_s",
                     "transit_acc_m_s2"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise PlanError(f"swarm: {name} must be a finite number > 0, got {v!r}")
        if not (isinstance(self.attempts, int) and self.attempts >= 1):
            raise PlanError(f"swarm: attempts must be an integer >= 1, got {self.attempts!r}")
        c = self.obstacle_clearance_m
        if c is not None and not (math.isfinite(c) and c >= 0):
            raise PlanError(f"swarm: obstacle_clearance_m must be >= 0, got {c!r}")

    @property
    def clearance_m(self) -> float:
        c = self.obstacle_clearance_m
        return self.min_separation_m / 2.0 if c is None else float(c)

    def field_config(self) -> DeconflictConfig:
        """The deconfliction config: given, or the defaults scaled to the minimum separation."""
        if self.deconflict is not None:
            return replace(self.deconflict, min_separation_m=self.min_separation_m,
                           obstacle_clearance_m=self.clearance_m, seed=self.seed)
        scale = self.min_separation_m / OUTDOOR_MIN_SEPARATION_M
        base = DeconflictConfig()
        return replace(base, min_separation_m=self.min_separation_m,
                       buffer_m=base.buffer_m * scale, obstacle_clearance_m=self.clearance_m,
                       stuck_deviation_m=base.stuck_deviation_m * scale, seed=self.seed)


@dataclass(frozen=True)
class SwarmPlan:
    """A verified swarm plan. Index i ↔ vehicle id i + 1.

    trajectories: what each drone flies (deconflicted); references: the undisturbed ones.
    work_index: which work item (`share_work` order) each drone flies.
    max_deviation_m: per drone, the largest distance between trajectory and reference.
    """

    trajectories: tuple[Trajectory, ...]
    references: tuple[Trajectory, ...]
    work_index: tuple[int, ...]
    max_deviation_m: tuple[float, ...]
    report: SeparationReport
    min_separation_limit_m: float
    extra: dict = field(default_factory=dict)

    @property
    def min_separation_m(self) -> float:
        return self.report.min_separation_m

    @property
    def worst_pair(self) -> tuple[int, int] | None:
        return self.report.worst_pair

    def summary(self) -> dict:
        """JSON-ready figures for summary.json (ids 1..N; inf → None)."""
        def fin(x: float | None) -> float | None:
            return None if x is None or not math.isfinite(x) else round(float(x), 4)

        r = self.report
        return {
            "min_separation_m": fin(r.min_separation_m),
            "min_separation_limit_m": self.min_separation_limit_m,
            "worst_pair": list(r.worst_pair) if r.worst_pair else None,
            "worst_t_s": fin(r.worst_t_s),
            "min_obstacle_clearance_m": fin(r.min_obstacle_clearance_m),
            "worst_obstacle": list(r.worst_obstacle) if r.worst_obstacle else None,
            "max_deviation_m": [fin(d) for d in self.max_deviation_m],
        }


def _with_transit(work: Trajectory, home: np.ndarray, land: np.ndarray, t_start: float,
                  speed: float, acc: float) -> Trajectory:
    """Above-home → start (then hover) → work at t_start → landing spot, light off in transit."""
    start, end = work.pos_enu_m[0], work.pos_enu_m[-1]
    above_home = np.array([home[0], home[1], start[2]])
    over_land = np.array([land[0], land[1], end[2]])
    lt, lp = transit_leg(above_home, start, speed, acc)
    pre_t, pre_p = list(lt[:-1]), list(lp[:-1])  # the leg without its last point (= start)
    t_arrive = float(lt[-1])
    if t_arrive < t_start - 1e-9:
        pre_t.append(t_arrive)
        pre_p.append(start)  # arrive, then hover until everyone is there
    t_work = work.t_s - work.t_s[0] + t_start
    bt, bp = transit_leg(end, over_land, speed, acc)
    ts = [*pre_t, *t_work, *(bt[1:] + t_work[-1])]
    ps = [*pre_p, *work.pos_enu_m, *bp[1:]]
    lo = [False] * len(pre_t) + list(work.light_on) + [False] * (len(bt) - 1)
    if pre_t:
        lo[len(pre_t)] = False
    col = ([work.color_rgb[0]] * len(pre_t) + list(work.color_rgb)
           + [work.color_rgb[-1]] * (len(bt) - 1))
    return Trajectory(np.asarray(ts), np.asarray(ps), np.asarray(lo), np.asarray(col))


def _compose(ref: Trajectory, t_grid: np.ndarray, dev: np.ndarray) -> Trajectory:
    """Reference + grid deviation; `ref` itself where the deviation is zero throughout.

    Outside the deviated stretches the reference's own samples are kept unchanged; inside them
    (grid steps with a non-zero deviation, plus one zero step either side) the trajectory is
    sampled on the grid only, so that its finite-difference speeds and accelerations are the
    planner's and not artefacts of mixing two samplings.
    """
    nz = np.any(dev != 0, axis=1)
    if not np.any(nz):
        return ref
    near = nz.copy()
    near[1:] |= nz[:-1]
    near[:-1] |= nz[1:]
    # stretches [t_a, t_b] of consecutive "near" grid steps
    edges = np.diff(np.concatenate([[0], near.astype(int), [0]]))
    starts, stops = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1) - 1
    keep = np.ones(len(ref), dtype=bool)
    # reference samples closer than a quarter grid step to a stretch are dropped too, so that no
    # two samples end up a hair apart (finite differences would blow up there)
    margin = 0.25 * float(np.min(np.diff(t_grid))) if len(t_grid) > 1 else 0.0
    for ka, kb in zip(starts, stops, strict=True):
        keep &= ~((ref.t_s > t_grid[ka] - margin) & (ref.t_s < t_grid[kb] + margin))
    t = np.union1d(ref.t_s[keep], t_grid[near])
    pos = np.column_stack([np.interp(t, ref.t_s, ref.pos_enu_m[:, d]) for d in range(3)])
    pos += np.column_stack([np.interp(t, t_grid, dev[:, d]) for d in range(3)])
    k = np.searchsorted(ref.t_s, t, side="left")
    inside = (t >= ref.t_s[0]) & (k < len(ref))
    kk = np.minimum(k, len(ref) - 1)
    light = np.where(inside, ref.light_on[kk], False)
    return Trajectory(t, pos, light, ref.color_rgb[kk])


def copy_offsets(cfg: SwarmConfig, n: int) -> np.ndarray:
    """The (n, 3) ENU slot offsets of `cfg.formation` for ``copy`` sharing ("custom": its own)."""
    if cfg.formation == "custom":
        return custom_offsets(cfg.custom_offsets_enu_m, n, cfg.min_separation_m)
    return formation_offsets(cfg.formation, n, cfg.spacing_m, cfg.heading_deg,
                             cfg.formation_plane)


def _transit_references(work: list[Trajectory], homes_enu_m: np.ndarray, n: int,
                        cfg: SwarmConfig) -> tuple[np.ndarray, list[Trajectory]]:
    """(work index per drone, references with light-off transit legs from homes to landings)."""
    homes = np.asarray(homes_enu_m, dtype=float)
    if homes.shape != (n, 3) or not np.all(np.isfinite(homes)):
        raise PlanError(f"swarm: homes_enu_m must be finite ({n}, 3), got {homes.shape}")
    lands = homes if cfg.landing_enu_m is None else np.asarray(cfg.landing_enu_m, dtype=float)
    if lands.ndim != 2 or lands.shape[1] != 3 or lands.shape[0] < n:
        raise PlanError(f"swarm: landing_enu_m must be (>= {n}, 3), got {lands.shape}")
    starts = np.array([w.pos_enu_m[0] for w in work])
    order = assign(homes, starts)
    ends = np.array([work[order[v]].pos_enu_m[-1] for v in range(n)])
    land_of = assign(ends, lands)
    t_start = max(float(transit_leg(np.array([*homes[v][:2], starts[order[v]][2]]),
                                    starts[order[v]], cfg.transit_speed_m_s,
                                    cfg.transit_acc_m_s2)[0][-1]) for v in range(n))
    t_start = math.ceil(t_start / cfg.dt_s - 1e-9) * cfg.dt_s
    refs = [_with_transit(work[order[v]], homes[v], lands[land_of[v]], t_start,
                          cfg.transit_speed_m_s, cfg.transit_acc_m_s2) for v in range(n)]
    return order, refs


def _common_grid(refs: list[Trajectory], dt_s: float) -> tuple[np.ndarray, np.ndarray]:
    """(t_grid (K,), positions (K, N, 3)): every reference sampled on one `dt_s` grid."""
    t_end = max(float(r.t_s[-1]) for r in refs)
    t_begin = min(float(r.t_s[0]) for r in refs)
    steps = max(math.ceil((t_end - t_begin) / dt_s - 1e-9), 1)
    t_grid = t_begin + dt_s * np.arange(steps + 1)
    grid = np.empty((len(t_grid), len(refs), 3))
    for i, r in enumerate(refs):
        for d in range(3):
            grid[:, i, d] = np.interp(t_grid, r.t_s, r.pos_enu_m[:, d])
    return t_grid, grid


def _deconflict_verified(
    refs: list[Trajectory], t_grid: np.ndarray, grid: np.ndarray, cfg: SwarmConfig,
) -> tuple[tuple[Trajectory, ...], Deviations, SeparationReport]:
    """Deconflict and verify, re-planning up to `cfg.attempts` times; raises SeparationError."""
    n = len(refs)
    base = cfg.field_config()
    failure: SeparationError | None = None
    for attempt in range(cfg.attempts):
        # later attempts: react earlier to closing drones (longer reaction time) and another
        # seed for the escape pushes; the static buffer stays, so that drones parked at a
        # formation's spacing never start pushing each other
        fcfg = replace(base, reaction_time_s=base.reaction_time_s * (1.0 + attempt),
                       seed=base.seed + attempt)
        devs: Deviations = deconflict(t_grid, lambda k: grid[k], n, fcfg, cfg.obstacles,
                                      settle_s=cfg.settle_s)
        dense = devs.dense()
        finals = tuple(_compose(refs[i], devs.t_s, dense[:, i, :]) for i in range(n))
        try:
            report = check_separation(finals, cfg.min_separation_m, cfg.obstacles,
                                      cfg.clearance_m, dt_s=cfg.dt_s)
            return finals, devs, report
        except SeparationError as exc:
            failure = exc
            if exc.t_s is not None and exc.t_s <= t_grid[0] + 1e-9:
                break  # already too close at the start: no field can help
    raise failure if failure is not None else PlanError("swarm: attempts must be >= 1")


def plan_swarm(
    trajectories: list[Trajectory],
    n_vehicles: int,
    homes_enu_m: np.ndarray | None = None,
    cfg: SwarmConfig | None = None,
) -> SwarmPlan:
    """Plan, deconflict and verify a swarm flight of `n_vehicles` (see the module docstring).

    trajectories: the drawing's timed trajectories (ENU metres), in drawing order.
    homes_enu_m: (n_vehicles, 3) home positions in ENU metres, or None for no transit legs.
    Raises PlanError for bad input, SeparationError when the verified plan is below a limit.
    """
    cfg = cfg or SwarmConfig()
    n = int(n_vehicles)
    if n < 1:
        raise PlanError(f"swarm: n_vehicles must be >= 1, got {n_vehicles!r}")
    offsets = copy_offsets(cfg, n) if cfg.share == "copy" else None
    work = share_work(list(trajectories), n, cfg.share, offsets, cfg.transit_speed_m_s,
                      retime=cfg.retime, transit_acc_m_s2=cfg.transit_acc_m_s2)
    if homes_enu_m is None:
        order, refs = np.arange(n), list(work)
    else:
        order, refs = _transit_references(work, homes_enu_m, n, cfg)
    t_grid, grid = _common_grid(refs, cfg.dt_s)
    finals, devs, report = _deconflict_verified(refs, t_grid, grid, cfg)
    return SwarmPlan(
        trajectories=finals,
        references=tuple(refs),
        work_index=tuple(int(o) for o in order),
        max_deviation_m=tuple(float(x) for x in devs.max_deviation_m),
        report=report,
        min_separation_limit_m=cfg.min_separation_m,
        extra={"deviated_samples": devs.deviated_samples, "grid_steps": len(t_grid)},
    )
