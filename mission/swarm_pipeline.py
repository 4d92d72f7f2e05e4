"""The multi-vehicle pipeline: a drawing → a verified swarm plan → checked missions per vehicle.

    drawing → `trajectories_for_drawing` (one trajectory with every stroke for ``copy``, one per
    stroke for ``split``) → `plan_swarm` (formation, sharing, assignment from the homes,
    deconfliction, separation check) → `plan_missions` (waypoints, items, safety checks)

Homes: given in ENU metres, or by default a horizontal grid of `n_vehicles` slots on the ground
centred on the plan's home (`PlanConfig.home_point`), `home_spacing_m` apart (default: the larger
of the formation spacing and twice the minimum separation). Each vehicle's home is its own
GeoPoint, converted from ENU through `mission.geo` (pymap3d).

The field's correction acceleration is limited to what the safety limits leave over the
pipeline's own timing (limits.max_acc_m_s2 − max_acc_m_s2 − 0.3 m/s², at least 0.5), its speed
to limits.max_speed_m_s − 0.2.

Split pieces are re-timed rest-to-rest with the pipeline's own timing (`mission.timing`), at
`PlanConfig.speed_m_s` and `max_acc_m_s2`.

The summary gains, at the top level, "min_separation_m", "worst_pair" (vehicle ids),
"worst_t_s", "min_obstacle_clearance_m", "worst_obstacle" ([vehicle id, obstacle index]),
"min_separation_limit_m" and "max_deviation_m" (a list, entry i for vehicle i + 1: the largest
distance between the flown trajectory and its undisturbed reference); each vehicle entry gains
"reference_deviation_m" (the same number; its own "max_deviation_m" stays the waypoint fit).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from mission.config import PlanConfig
from mission.formation import formation_offsets
from mission.geo import enu_to_geodetic, geodetic_to_enu
from mission.model import Drawing, GeoPoint
from mission.pipeline import PlanResult, plan_missions, trajectories_for_drawing
from mission.swarm import SwarmConfig, SwarmPlan, plan_swarm
from mission.timing import time_path


def default_homes_enu(n_vehicles: int, cfg: PlanConfig, spacing_m: float) -> np.ndarray:
    """(n, 3) ENU homes: a ground grid centred on the plan's home, `spacing_m` apart."""
    h = cfg.home_point
    centre = geodetic_to_enu(h.lat_deg, h.lon_deg, h.alt_amsl_m, cfg.origin)[0]
    return formation_offsets("grid", n_vehicles, spacing_m) + centre


def field_within_limits(swarm: SwarmConfig, cfg: PlanConfig) -> SwarmConfig:
    """`swarm` with the field's limits fitted to what the safety limits leave (module doc)."""
    if swarm.deconflict is not None:
        return swarm
    # corrections on top of the pipeline's timing must stay inside the safety limits: the
    # reference uses up to max_acc_m_s2 itself, 0.3 m/s² margin for sampling effects
    field = swarm.field_config()
    acc = max(0.5, cfg.limits.max_acc_m_s2 - cfg.max_acc_m_s2 - 0.3)
    field = replace(field, max_accel_m_s2=acc,
                    max_attraction_m_s2=min(field.max_attraction_m_s2, 0.4 * acc),
                    max_speed_m_s=max(0.5, cfg.limits.max_speed_m_s - 0.2))
    return replace(swarm, deconflict=field)


def plan_swarm_drawing(
    drawing: Drawing,
    cfg: PlanConfig,
    n_vehicles: int,
    swarm: SwarmConfig,
    homes_enu_m: np.ndarray | None = None,
    home_spacing_m: float | None = None,
    check: bool = True,
) -> tuple[PlanResult, SwarmPlan]:
    """Plan `drawing` for `n_vehicles` (see the module docstring); ids 1..N."""
    if swarm.share == "split":
        trajs = trajectories_for_drawing(drawing, cfg, [[i] for i in range(len(drawing.strokes))])
    else:
        trajs = trajectories_for_drawing(drawing, cfg)
    if homes_enu_m is None:
        spacing = home_spacing_m or max(swarm.spacing_m, 2.0 * swarm.min_separation_m)
        homes_enu_m = default_homes_enu(n_vehicles, cfg, spacing)
    homes_enu_m = np.asarray(homes_enu_m, dtype=float)

    def retime(pos: np.ndarray) -> np.ndarray:
        return time_path(pos, cfg.speed_m_s, cfg.max_acc_m_s2)

    swarm = field_within_limits(swarm, cfg)
    plan = plan_swarm(trajs, n_vehicles, homes_enu_m, replace(swarm, retime=retime))
    lat, lon, alt = enu_to_geodetic(homes_enu_m, cfg.origin)
    homes = [GeoPoint(float(a), float(b), float(c)) for a, b, c in zip(lat, lon, alt, strict=True)]
    result = plan_missions(plan.trajectories, cfg, homes, check=check)
    figures = plan.summary()
    summary = dict(result.summary)
    summary.update(figures)
    summary["vehicles"] = [
        {**v, "reference_deviation_m": figures["max_deviation_m"][i]}
        for i, v in enumerate(result.summary["vehicles"])
    ]
    summary["swarm"] = {
        "vehicles": n_vehicles, "formation": swarm.formation, "spacing_m": swarm.spacing_m,
        "share": swarm.share, "obstacles": [o.describe() for o in swarm.obstacles],
        "obstacle_clearance_m": swarm.clearance_m, "work_index": list(plan.work_index),
    }
    return replace(result, summary=summary), plan
