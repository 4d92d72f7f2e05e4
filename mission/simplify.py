"""Keeping a mission within PX4's item limit by simplification with a stated deviation.

Waypoints are first chosen at `cfg.max_deviation_m` (see `mission.waypoints`). When the items
would exceed `cfg.limits.max_items` (PX4: 10000; a waypoint with a speed change costs two), the
allowed deviation is raised step by step (×1.5, the same 3-D Ramer–Douglas–Peucker refinement),
never above `cfg.max_simplify_deviation_m`; the deviation actually reached is measured over
every trajectory sample and reported. A plan that cannot fit raises InfeasibleError — it is
never silently truncated.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from mission.config import PlanConfig
from mission.errors import InfeasibleError
from mission.items import mission_items
from mission.model import GeoPoint, MissionItem, Trajectory
from mission.waypoints import WaypointPlan, choose_waypoints


def with_corner_holds(wp: WaypointPlan, hold_s: float) -> WaypointPlan:
    """`wp` with at least `hold_s` of hold (param1) at every interior corner. Any hold > 0
    makes PX4 stop at the waypoint instead of flying through it at its corner speed, which it
    otherwise passes with the vertical speed lagging: measured on the simulator (PX4's
    PositionSmoothing), a corner-drawn square went from 10.0 / 28.0 cm to 5.1 / 13.9 cm (mean /
    max) and 70 % → 98.8 % light coverage for ~0.1 s + the stop per corner."""
    if hold_s <= 0 or len(wp) < 3:
        return wp
    inner = np.zeros(len(wp), dtype=bool)
    inner[1:-1] = wp.corner[1:-1]
    return replace(wp, hold_s=np.where(inner, np.maximum(wp.hold_s, hold_s), wp.hold_s))


def fit_item_budget(traj: Trajectory, cfg: PlanConfig, home: GeoPoint
                    ) -> tuple[WaypointPlan, tuple[MissionItem, ...], dict]:
    """Waypoints and items within the item limit; info: tolerance used, deviation reached."""
    tol = cfg.max_deviation_m
    limit = cfg.limits.max_items
    while True:
        wp = with_corner_holds(
            choose_waypoints(traj, cfg.acceptance_radius_m, tol, cfg.corner_angle_deg),
            cfg.corner_hold_s)
        colors = traj.color_rgb[wp.index[1:]]
        items = mission_items(wp, colors, cfg, home)
        if len(items) <= limit:
            return wp, items, {"tolerance_m": tol, "max_deviation_m": wp.max_deviation_m,
                               "simplified": tol > cfg.max_deviation_m}
        if tol >= cfg.max_simplify_deviation_m:
            raise InfeasibleError(
                f"{len(items)} mission items exceed the limit of {limit} even with a deviation "
                f"of {tol:.3g} m (max_simplify_deviation_m = {cfg.max_simplify_deviation_m:g});"
                f" split the drawing or allow a larger deviation")
        tol = min(tol * 1.5, cfg.max_simplify_deviation_m)
