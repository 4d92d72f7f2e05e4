"""The single-vehicle pipeline, from a drawing to checked per-vehicle missions.

    stroke (px) → smoothing (px, real t_s) → canvas metres (+ depth) → pen dead-band
    (jitter_step_m) → resample (spacing_m)
    → ENU → timing → Trajectory (light on along strokes, off on pen-up transitions)
    ── seam: formation / deconfliction work on list[Trajectory] here ──
    → waypoints → items (budgeted to the item limit) → safety checks → VehicleMission

`trajectories_for_drawing(drawing, cfg, groups)` makes one Trajectory per group of strokes
(default: all strokes, in order, one vehicle). `plan_missions(trajs, cfg, homes)` turns any
trajectories (ENU from cfg.origin) into checked missions plus a summary; `plan_drawing` chains
the two. Trajectory samples: `light_on[i]` tells whether the segment arriving at sample i is
painted (sample 0 takes the state of the first segment); every stroke and every transition
starts and ends at rest.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from mission.canvas import canvas_to_enu, depth_to_canvas_z, pixels_to_canvas
from mission.config import PlanConfig
from mission.drawing import validate_drawing
from mission.errors import DrawingError, PlanError
from mission.items import fence_items
from mission.model import Drawing, GeoPoint, Stroke, Trajectory, VehicleMission
from mission.px4_tuning import px4_params_for, px4_stroke_time_s, speed_capped_legs
from mission.resample import drop_jitter, resample_equidistant
from mission.safety import check_mission
from mission.simplify import fit_item_budget
from mission.smoothing import alpha_beta_smooth
from mission.start_sync import synchronize_starts
from mission.timing import time_path
from mission.waypoints import WaypointPlan


@dataclass(frozen=True)
class StrokePath:
    """One processed stroke: resampled ENU metres (M, 3) and its light colour."""

    pos_enu_m: np.ndarray
    color_rgb: tuple[int, int, int]


@dataclass(frozen=True)
class PlanResult:
    """Missions (one per trajectory, vehicle ids 1..N), their waypoints and a summary dict."""

    missions: tuple[VehicleMission, ...]
    waypoints: tuple[WaypointPlan, ...]
    px4_params: tuple[dict[str, float], ...]
    summary: dict


def stroke_path(stroke: Stroke, image_size_px: tuple[int, int], cfg: PlanConfig,
                index: int = 0) -> StrokePath:
    """Smooth (in pixels, real time steps), place on the canvas, resample, map to ENU."""
    sm = alpha_beta_smooth(stroke.t_s, stroke.points_px, cfg.smoothing_alpha, cfg.beta)
    depth = None
    if stroke.depth_m is not None:
        depth = alpha_beta_smooth(stroke.t_s, stroke.depth_m, cfg.smoothing_alpha, cfg.beta)
    xy = pixels_to_canvas(sm, image_size_px, cfg.canvas_width_m)
    z = depth_to_canvas_z(depth, len(xy), cfg.depth_range_m, cfg.depth_span_m)
    canvas = np.column_stack([xy, z])
    canvas = canvas[drop_jitter(canvas, cfg.jitter_step_m)]
    try:
        res, _ = resample_equidistant(canvas, cfg.spacing_m)
    except DrawingError as exc:
        raise DrawingError(f"stroke {index}: {exc}") from None
    return StrokePath(canvas_to_enu(res, cfg.heading_deg, cfg.base_alt_m), stroke.color_rgb)


def stroke_paths(drawing: Drawing, cfg: PlanConfig) -> list[StrokePath]:
    validate_drawing(drawing)
    return [stroke_path(s, drawing.image_size_px, cfg, i) for i, s in enumerate(drawing.strokes)]


def trajectory_from_paths(paths: Sequence[StrokePath], cfg: PlanConfig,
                          t0_s: float = 0.0) -> Trajectory:
    """Join stroke paths with straight pen-up transitions and time everything rest-to-rest."""
    if not paths:
        raise PlanError("no strokes to fly")
    t_parts, p_parts, l_parts, c_parts = [], [], [], []
    t_end = t0_s
    prev_end: np.ndarray | None = None

    def add(pos: np.ndarray, speed: float, lit: bool, color: tuple[int, int, int]) -> None:
        nonlocal t_end
        t = time_path(pos, speed, cfg.max_acc_m_s2)
        first = 1 if t_parts else 0
        t_parts.append(t[first:] + t_end)
        p_parts.append(pos[first:])
        l_parts.append(np.full(len(pos) - first, lit))
        c_parts.append(np.tile(np.array(color, float), (len(pos) - first, 1)))
        t_end = float(t_parts[-1][-1])

    def hold(pos: np.ndarray, dt: float, color) -> None:
        nonlocal t_end
        t_parts.append(np.array([t_end + dt]))
        p_parts.append(pos[None, :])
        l_parts.append(np.array([False]))
        c_parts.append(np.array([color], float))
        t_end += dt

    for path in paths:
        start = path.pos_enu_m[0]
        if prev_end is not None:
            gap = float(np.linalg.norm(start - prev_end))
            if gap > 1e-9:
                n = max(1, int(np.ceil(gap / cfg.spacing_m)))
                line = prev_end + np.linspace(0.0, 1.0, n + 1)[:, None] * (start - prev_end)
                line[-1] = start  # exactly, so that a hold there is a zero-length segment
                add(line, cfg.pen_up_speed_m_s, False, path.color_rgb)
        elif cfg.pen_hold_s > 0:
            t_parts.append(np.array([t_end]))
            p_parts.append(start[None, :])
            l_parts.append(np.array([False]))
            c_parts.append(np.array([path.color_rgb], float))
        if cfg.pen_hold_s > 0:
            hold(start, cfg.pen_hold_s, path.color_rgb)
        add(path.pos_enu_m, cfg.speed_m_s, True, path.color_rgb)
        prev_end = path.pos_enu_m[-1]
    light = np.concatenate(l_parts)
    if len(light) > 1 and not light[0]:
        light[0] = light[1]
    return Trajectory(t_s=np.concatenate(t_parts), pos_enu_m=np.concatenate(p_parts),
                      light_on=light, color_rgb=np.concatenate(c_parts))


def trajectories_for_drawing(drawing: Drawing, cfg: PlanConfig,
                             groups: Sequence[Sequence[int]] | None = None) -> list[Trajectory]:
    """One Trajectory per group of stroke indices (default: one group with every stroke)."""
    paths = stroke_paths(drawing, cfg)
    if groups is None:
        groups = [list(range(len(paths)))]
    out = []
    for g, idx in enumerate(groups):
        if not idx:
            raise PlanError(f"stroke group {g} is empty")
        bad = [i for i in idx if not 0 <= i < len(paths)]
        if bad:
            raise PlanError(f"stroke group {g}: no stroke {bad[0]} (drawing has {len(paths)})")
        out.append(trajectory_from_paths([paths[i] for i in idx], cfg))
    return out


def _mission(traj: Trajectory, cfg: PlanConfig, home: GeoPoint,
             vehicle_id: int) -> tuple[VehicleMission, WaypointPlan, dict]:
    wp, items, info = fit_item_budget(traj, cfg, home)
    fence = fence_items(cfg.geofence.polygon_latlon_deg) if cfg.geofence is not None else ()
    vm = VehicleMission(vehicle_id=vehicle_id, items=items, home=home, trajectory=traj,
                        cruise_speed_m_s=cfg.speed_m_s, fence_items=fence)
    return vm, wp, info


def missions_for_trajectories(trajs: Sequence[Trajectory], cfg: PlanConfig,
                              homes: Sequence[GeoPoint] | None = None) -> list[VehicleMission]:
    """Unchecked missions for trajectories (ids 1..N); `plan_missions` also checks them."""
    return list(plan_missions(trajs, cfg, homes, check=False).missions)


def plan_missions(trajs: Sequence[Trajectory], cfg: PlanConfig,
                  homes: Sequence[GeoPoint] | None = None, check: bool = True) -> PlanResult:
    """Waypoints, items, safety checks and summary for each trajectory (vehicle ids 1..N)."""
    if homes is None:
        homes = [cfg.home_point] * len(trajs)
    if len(homes) != len(trajs):
        raise PlanError(f"{len(trajs)} trajectories but {len(homes)} homes")
    missions, wps, params, vehicles, checks = [], [], [], [], {}
    built = [_mission(traj, cfg, home, i + 1)
             for i, (traj, home) in enumerate(zip(trajs, homes, strict=True))]
    sync = None
    if len(built) > 1:  # PX4 times each mission itself: hold at the sync points
        ms, ws, sync = synchronize_starts([b[0] for b in built], [b[1] for b in built], cfg)
        built = [(m, w, b[2]) for m, w, b in zip(ms, ws, built, strict=True)]
    for i, ((vm, wp, info), traj, home) in enumerate(zip(built, trajs, homes, strict=True)):
        vid = i + 1
        if check:
            checks[f"vehicle_{vid}"] = check_mission(
                vm, cfg.origin, cfg.limits, cfg.geofence,
                painting_s=px4_stroke_time_s(wp, None, cfg.acceptance_radius_m))
        p = px4_params_for(wp)
        missions.append(vm)
        wps.append(wp)
        params.append(p)
        pos = traj.pos_enu_m
        vehicles.append({
            "id": vid,
            "items": len(vm.items),
            "waypoints": len(wp),
            "length_m": round(traj.length_m, 4),
            "duration_s": round(traj.duration_s, 4),
            "bounds_enu_m": [pos.min(axis=0).round(4).tolist(), pos.max(axis=0).round(4).tolist()],
            "max_deviation_m": round(info["max_deviation_m"], 4),
            "home": [home.lat_deg, home.lon_deg, home.alt_amsl_m],
            "px4_params": p,
            "px4_speed_capped_legs": speed_capped_legs(wp, p),
        })
    summary = {
        "vehicles": vehicles,
        "checks": {"passed": check, **checks},
        "start_sync": sync,
        "config": {
            "origin": [cfg.origin.lat_deg, cfg.origin.lon_deg, cfg.origin.alt_amsl_m],
            "heading_deg": cfg.heading_deg, "canvas_width_m": cfg.canvas_width_m,
            "base_alt_m": cfg.base_alt_m, "speed_m_s": cfg.speed_m_s,
            "spacing_m": cfg.spacing_m, "max_acc_m_s2": cfg.max_acc_m_s2,
            "acceptance_radius_m": cfg.acceptance_radius_m,
            "altitude_frame": cfg.altitude_frame, "end_action": cfg.end_action,
            "light": cfg.light.to_json(),
        },
    }
    return PlanResult(missions=tuple(missions), waypoints=tuple(wps), px4_params=tuple(params),
                      summary=summary)


def plan_drawing(drawing: Drawing, cfg: PlanConfig) -> PlanResult:
    """The whole single-vehicle pipeline (see module doc)."""
    return plan_missions(trajectories_for_drawing(drawing, cfg), cfg)
