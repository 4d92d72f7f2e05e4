"""Keeping a mission within PX4's item limit by simplification with a stated deviation.

Waypoints are first chosen at `cfg.max_deviation_m` (see `mission.waypoints`). When the items
would exceed `cfg.limits.max_items` (PX4: 10000; a waypoint with a speed change costs two), the
allowed deviation is raised step by step (×1.5, the same 3-D Ramer–Douglas–Peucker refinement),
never above `cfg.max_simplify_deviation_m`; the deviation actually reached is measured over
every trajectory sample and reported. A plan that cannot fit raises InfeasibleError — it is
never silently truncated.
"""

from __future__ import annotations

from mission.config import PlanConfig
from mission.errors import InfeasibleError
from mission.items import mission_items
from mission.model import GeoPoint, MissionItem, Trajectory
from mission.waypoints import WaypointPlan, choose_waypoints


def fit_item_budget(traj: Trajectory, cfg: PlanConfig, home: GeoPoint
                    ) -> tuple[WaypointPlan, tuple[MissionItem, ...], dict]:
    """Waypoints and items within the item limit; info: tolerance used, deviation reached."""
    tol = cfg.max_deviation_m
    limit = cfg.limits.max_items
    while True:
        wp = choose_waypoints(traj, cfg.acceptance_radius_m, tol, cfg.corner_angle_deg)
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
