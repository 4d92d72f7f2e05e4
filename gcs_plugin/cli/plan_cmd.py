"""`dronepaint plan`: a drawing JSON → per-vehicle QGC .plan and WPL files, the verified timed
trajectories (`vehicle_<id>.trajectory.csv`, see `plan_io.trajectory_files`; `dronepaint fly`
re-checks the separation on them) + summary.json.

Everything is built in a temporary directory next to DIR and renamed into place at the end, so
an error (bad input exit 2, a failed safety check) leaves nothing half-written: DIR either
holds a complete previous result or the complete new one.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import tempfile
from collections.abc import Callable, Sequence
from dataclasses import replace
from pathlib import Path

from gcs_plugin.cli.arg_types import float_in, int_in
from gcs_plugin.cli.stage_progress import StageProgress
from gcs_plugin.errors import UsageError
from gcs_plugin.flight_defaults import BATTERY_RESERVE_FRAC, ENDURANCE_S, MIN_SEPARATION_M
from gcs_plugin.plan_io.show_files import ROUNDING_BOUND_M, write_show_files
from gcs_plugin.plan_io.trajectory_files import trajectory_path, write_trajectory_csv
from mission.config import (
    FRAME_GLOBAL_INT,
    FRAME_GLOBAL_RELATIVE_ALT_INT,
    LightConfig,
    PlanConfig,
    SafetyLimits,
)
from mission.errors import PlanError
from mission.files import plan_to_text, read_drawing, read_geofence, wpl_to_text
from mission.formation import FORMATION_ORDER
from mission.model import GeoPoint, Trajectory
from mission.networks import MAX_PER_NETWORK, MavlinkAddress, assign_addresses, networks_summary
from mission.obstacle_files import load_formation_file, load_obstacles
from mission.pipeline import PlanResult, plan_missions, trajectories_for_drawing
from mission.show_pipeline import HOME_LAYOUTS, plan_show_drawing
from mission.show_plan import ShowPlan
from mission.swarm import SwarmConfig
from mission.swarm_pipeline import plan_swarm_drawing

#: Ranges of the numeric options (a value outside is refused, never clamped).
MAX_SPEED_M_S = SafetyLimits().max_speed_m_s  # what the safety check allows
MAX_CANVAS_WIDTH_M = 2 * SafetyLimits().max_distance_from_home_m
MIN_SPACING_M = 0.001
MAX_ALT_M = 1000.0
MIN_AMSL_M, MAX_AMSL_M = -500.0, 9000.0  # the Dead Sea shore to above Everest
MAX_VEHICLES = 20000  # a plan; one MAVLink network flies ids 1..250 (`fly`)
SHOW_MIN_VEHICLES = 251  # above one network's ids: the show-scale planner (mission.show_pipeline)
SPEED = float_in(0, MAX_SPEED_M_S, unit="m/s", lo_open=True)
CANVAS_WIDTH = float_in(0, MAX_CANVAS_WIDTH_M, unit="m", lo_open=True)
SPACING = float_in(MIN_SPACING_M, 10, unit="m")


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "plan", help="plan a drawing into PX4 missions (.plan, .waypoints, summary.json)",
        description="Turn a drawing (JSON strokes in pixels) into checked, GPS-referenced PX4 "
                    "missions: DIR/vehicle_<id>.plan, DIR/vehicle_<id>.waypoints, "
                    "DIR/vehicle_<id>.trajectory.csv (the verified timed trajectory: t_s, "
                    "ENU metres from --origin, light) and DIR/summary.json.")
    p.add_argument("drawing", help="drawing JSON file")
    _add_placement_options(p)
    _add_path_options(p)
    _add_light_options(p)
    _add_stroke_options(p)
    add_battery_arguments(p)
    p.add_argument("--out", required=True, metavar="DIR")
    add_swarm_arguments(p)
    p.add_argument("--vehicles-per-network", type=int_in(1, MAX_PER_NETWORK),
                   default=MAX_PER_NETWORK, metavar="N",
                   help="MAVLink networks (mission.networks): vehicles in id order fill network "
                        "0 with system ids 1..N, then network 1, …; each .plan and summary.json "
                        f"say which (default {MAX_PER_NETWORK}, the most one network's one-byte "
                        "ids hold)")
    p.set_defaults(func=run)


# The defaults are the mission pipeline's own (`mission.config`), read from its dataclasses.
_PLAN, _LIGHT = PlanConfig, LightConfig


def _add_placement_options(p: argparse.ArgumentParser) -> None:
    """Where the canvas is: --origin, --home, --heading, --canvas-width, --base-alt."""
    p.add_argument("--origin", required=True, metavar="LAT,LON,ALT_AMSL",
                   help="geodetic origin of the canvas (degrees, degrees, metres AMSL)")
    p.add_argument("--home", metavar="LAT,LON,ALT_AMSL", help="home position (default: origin)")
    p.add_argument("--heading", type=float_in(-360, 360, unit="deg"), default=_PLAN.heading_deg,
                   metavar="DEG", help=f"compass direction the drawing faces (default "
                                       f"{_PLAN.heading_deg:g}: seen from the south)")
    p.add_argument("--canvas-width", type=CANVAS_WIDTH, default=_PLAN.canvas_width_m, metavar="M")
    p.add_argument("--base-alt", type=float_in(-MAX_ALT_M, MAX_ALT_M, unit="m"),
                   default=_PLAN.base_alt_m, metavar="M",
                   help="height of the canvas bottom above the origin")


def _add_path_options(p: argparse.ArgumentParser) -> None:
    """The trajectory and its mission: --speed, --spacing, --max-acc, --acceptance-radius,
    --max-deviation, --alt-frame, --end, --no-takeoff."""
    p.add_argument("--speed", type=SPEED, default=_PLAN.speed_m_s, metavar="M_S",
                   help=f"painting speed, at most the safety limit {MAX_SPEED_M_S:g} m/s")
    p.add_argument("--spacing", type=SPACING, default=_PLAN.spacing_m, metavar="M",
                   help="trajectory resampling spacing")
    p.add_argument("--max-acc", type=float_in(0, SafetyLimits().max_acc_m_s2, unit="m/s²",
                                             lo_open=True), default=_PLAN.max_acc_m_s2,
                   metavar="M_S2")
    p.add_argument("--acceptance-radius", type=float_in(0, 100, unit="m", lo_open=True),
                   default=_PLAN.acceptance_radius_m, metavar="M")
    p.add_argument("--max-deviation", type=float_in(0, 10, unit="m", lo_open=True),
                   default=_PLAN.max_deviation_m, metavar="M",
                   help="allowed distance between the trajectory and the waypoint polyline")
    p.add_argument("--alt-frame", choices=("amsl", "relative"), default="amsl",
                   help="mission altitude frame (default amsl: immune to PX4's home-altitude "
                        "re-estimation)")
    p.add_argument("--end", choices=("land", "rtl", "hold"), default=_PLAN.end_action)
    p.add_argument("--no-takeoff", action="store_true", help="no NAV_TAKEOFF item")


def _add_light_options(p: argparse.ArgumentParser) -> None:
    """How the light is driven: --light-command, --light-output, --light-set, --pwm-on/off,
    --rgb-sets."""
    p.add_argument("--light-command", choices=("actuator", "servo"), default=_LIGHT.command,
                   help="actuator (default): MAV_CMD_DO_SET_ACTUATOR, PX4's payload outputs; "
                        "servo: MAV_CMD_DO_SET_SERVO, only for autopilots that accept it (PX4 "
                        "rejects it in missions)")
    p.add_argument("--light-output", type=int_in(1, 16), default=_LIGHT.output, metavar="N",
                   help=f"autopilot output wired to the LED controller (default {_LIGHT.output}; "
                        "PX4: fly sets PWM_MAIN_FUNC<N> to 300 + --light-set)")
    p.add_argument("--light-set", type=int_in(1, 6), default=_LIGHT.actuator_set, metavar="N",
                   help=f"DO_SET_ACTUATOR parameter 1..6 of the light (default "
                        f"{_LIGHT.actuator_set})")
    p.add_argument("--pwm-on", type=int_in(800, 2200, unit="µs"), default=_LIGHT.pwm_on_us,
                   help="servo command: PWM on, µs")
    p.add_argument("--pwm-off", type=int_in(800, 2200, unit="µs"), default=_LIGHT.pwm_off_us,
                   help="servo command: PWM off, µs")
    p.add_argument("--rgb-sets", metavar="R,G,B",
                   help="three actuator sets (or servo outputs) driven with the stroke colour")


def _add_stroke_options(p: argparse.ArgumentParser) -> None:
    """Between and inside strokes, and the fence: --transition-speed, --pen-hold,
    --corner-hold, --depth-span, --geofence."""
    p.add_argument("--transition-speed", type=SPEED, metavar="M_S",
                   help="pen-up speed between strokes (default: --speed)")
    p.add_argument("--pen-hold", type=float_in(0, 600, unit="s"), default=_PLAN.pen_hold_s,
                   metavar="S", help="hold at each stroke start before painting")
    p.add_argument("--corner-hold", type=float_in(0, 60, unit="s"), default=_PLAN.corner_hold_s,
                   metavar="S",
                   help="hold at every interior corner so PX4 stops there instead of cutting "
                        f"it (default {_PLAN.corner_hold_s:g}; 0 flies through)")
    p.add_argument("--depth-span", type=float_in(0, 100, unit="m"), default=_PLAN.depth_span_m,
                   metavar="M", help="canvas depth the hand distance maps onto (0: flat)")
    p.add_argument("--geofence", metavar="FILE",
                   help="geofence JSON ({polygon_latlon_deg, min/max_alt_rel_home_m}) or .plan")


def add_battery_arguments(p: argparse.ArgumentParser) -> None:
    """Battery margin (`mission.safety.check_battery`), shared with `dronepaint fly`."""
    p.add_argument("--endurance-s", type=float_in(0, 86400, unit="s", lo_open=True),
                   default=ENDURANCE_S, metavar="S",
                   help=f"flight time of a full battery, seconds (default {ENDURANCE_S:g}: a "
                        "typical light-painting quad; use your airframe's measured hover time)")
    p.add_argument("--battery-reserve", type=float_in(0, 1, hi_open=True),
                   default=BATTERY_RESERVE_FRAC, metavar="FRAC",
                   help="fraction of a full battery that must be left at touchdown "
                        f"(default {BATTERY_RESERVE_FRAC:g})")


def battery_limits(args: argparse.Namespace, limits: SafetyLimits | None = None) -> SafetyLimits:
    """`limits` (default SafetyLimits()) with --endurance-s / --battery-reserve; bad values are
    a UsageError naming the option."""
    if not (0 < args.endurance_s < float("inf")):
        raise UsageError(f"--endurance-s must be a positive number of seconds, got "
                         f"{args.endurance_s}")
    if not 0.0 <= args.battery_reserve < 1.0:
        raise UsageError(f"--battery-reserve must be a fraction in [0, 1), got "
                         f"{args.battery_reserve}")
    return replace(limits or SafetyLimits(), endurance_s=args.endurance_s,
                   battery_reserve_frac=args.battery_reserve)


def add_swarm_arguments(p: argparse.ArgumentParser) -> None:
    """Swarm options (issue 6): formation, sharing, verified separation, obstacles."""
    g = p.add_argument_group("swarm", "several vehicles: formation, deconfliction, separation")
    g.add_argument("--vehicles", type=int_in(1, MAX_VEHICLES), default=1, metavar="N",
                   help="number of vehicles (ids 1..N); > 1, or --obstacles, plans a swarm; "
                        f"with --share copy more than {SHOW_MIN_VEHICLES - 1} use the "
                        "show-scale planner (families of translated copies, progress on "
                        "stderr)")
    g.add_argument("--formation", default="line", metavar="line|grid|circle|v|FILE",
                   help="slot layout for --share copy, or a JSON file {offsets_enu_m: [[e,n,u]]}")
    g.add_argument("--formation-spacing", type=float_in(0, 1000, unit="m", lo_open=True),
                   default=8.0, metavar="M",
                   help="distance between neighbouring slots (copies), default 8")
    g.add_argument("--formation-plane", choices=("vertical", "horizontal"), default="vertical",
                   help="vertical: copies tiled on the canvas plane (default); horizontal: on "
                        "the ground plane")
    g.add_argument("--share", choices=("copy", "split"), default="copy",
                   help="copy: every vehicle flies the whole drawing at its slot; split: the "
                        "vehicles share the strokes (cut by length) and draw together")
    g.add_argument("--min-separation", type=float_in(0, 100, unit="m", lo_open=True),
                   default=MIN_SEPARATION_M, metavar="M",
                   help="verified minimum distance between vehicles (1.5 outdoors, 0.3 indoors)")
    g.add_argument("--obstacles", metavar="FILE.json",
                   help="obstacles in ENU metres (spheres, cylinders, boxes, ground, geofence)")
    g.add_argument("--home-spacing", type=float_in(0, 1000, unit="m", lo_open=True), metavar="M",
                   help="spacing of the default home grid around --home")
    g.add_argument("--home-layout", choices=HOME_LAYOUTS, default="grid",
                   help="show-scale planner (--share copy, more than "
                        f"{SHOW_MIN_VEHICLES - 1} vehicles): grid (default) = a ground grid "
                        "around --home; under = a pad straight below each slot (simultaneous "
                        "vertical take-off); layered = a vertical formation laid flat behind "
                        "itself (each row flies to the wall in its own layer)")


def parse_geopoint(text: str, what: str) -> GeoPoint:
    parts = text.split(",")
    try:
        vals = [float(v) for v in parts]
    except ValueError:
        vals = []
    if len(vals) != 3 or not all(abs(v) < float("inf") for v in vals):
        raise UsageError(f"{what} must be LAT,LON,ALT_AMSL (three numbers), got {text!r}")
    if not (-90 <= vals[0] <= 90 and -180 <= vals[1] <= 180):
        raise UsageError(f"{what}: latitude/longitude out of range in {text!r}")
    if not MIN_AMSL_M <= vals[2] <= MAX_AMSL_M:
        raise UsageError(f"{what}: altitude {vals[2]:g} m AMSL is outside [{MIN_AMSL_M:g}, "
                         f"{MAX_AMSL_M:g}] m in {text!r}")
    return GeoPoint(*vals)


def config_from_args(args: argparse.Namespace) -> PlanConfig:
    origin = parse_geopoint(args.origin, "--origin")
    home = parse_geopoint(args.home, "--home") if args.home else None
    fence = read_geofence(args.geofence) if args.geofence else None
    return PlanConfig(
        origin=origin, home=home, heading_deg=args.heading, canvas_width_m=args.canvas_width,
        base_alt_m=args.base_alt, speed_m_s=args.speed, spacing_m=args.spacing,
        max_acc_m_s2=args.max_acc, acceptance_radius_m=args.acceptance_radius,
        max_deviation_m=args.max_deviation,
        altitude_frame=FRAME_GLOBAL_INT if args.alt_frame == "amsl"
        else FRAME_GLOBAL_RELATIVE_ALT_INT,
        end_action=args.end, takeoff=not args.no_takeoff,
        light=LightConfig(command=args.light_command, actuator_set=args.light_set,
                          output=args.light_output, pwm_on_us=args.pwm_on,
                          pwm_off_us=args.pwm_off, rgb_sets=_rgb_sets(args.rgb_sets)),
        transition_speed_m_s=args.transition_speed, pen_hold_s=args.pen_hold,
        corner_hold_s=args.corner_hold,
        depth_span_m=args.depth_span, geofence=fence, limits=battery_limits(args))


def _rgb_sets(text: str | None) -> tuple[int, int, int] | None:
    if not text:
        return None
    try:
        r, g, b = (int(v) for v in text.split(","))
    except ValueError:
        raise UsageError(f"--rgb-sets must be three integers R,G,B, got {text!r}") from None
    return r, g, b


def write_outputs(result: PlanResult, cfg: PlanConfig, out: Path,
                  trajectories: Sequence[Trajectory] = (),
                  progress: Callable[[str, int, int], None] | None = None,
                  show_plan: ShowPlan | None = None,
                  per_network: int = MAX_PER_NETWORK) -> None:
    """Write every file into a fresh temp dir beside `out`, then swap it into place.
    `trajectories[i]` (if given) belongs to `result.missions[i]`. Each vehicle gets its MAVLink
    address (`mission.networks`, `per_network` vehicles per network): in its .plan and in the
    summary (`vehicles[].network` / `system_id`, `networks`). A show-scale plan
    (`show_plan`) writes its files per family (`gcs_plugin.plan_io.show_files`, the same bytes) and
    summary.json without indentation (json's C encoder)."""
    out = out.resolve()
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", dir=out.parent))
    addresses = _addresses(result, per_network)
    try:
        fences = (cfg.geofence.polygon_latlon_deg,) if cfg.geofence is not None else ()
        total = len(result.missions)
        if show_plan is not None:
            write_show_files(tmp, show_plan, result.missions, fences, progress, addresses)
        for k, vm in enumerate(() if show_plan is not None else result.missions):
            a = addresses[vm.vehicle_id]
            (tmp / f"vehicle_{vm.vehicle_id}.plan").write_text(plan_to_text(
                vm.items, vm.home, vm.cruise_speed_m_s, vm.cruise_speed_m_s, fences,
                mavlink=(a.network, a.system_id)))
            (tmp / f"vehicle_{vm.vehicle_id}.waypoints").write_text(wpl_to_text(vm.items, vm.home))
            if k < len(trajectories):
                write_trajectory_csv(trajectory_path(tmp, vm.vehicle_id), trajectories[k])
            if progress is not None and (k % 100 == 99 or k == total - 1):
                progress("writing", k + 1, total)
        indent = 2 if total < SHOW_MIN_VEHICLES else None
        (tmp / "summary.json").write_text(json.dumps(result.summary, indent=indent) + "\n")
        old = None
        if out.exists():
            if not out.is_dir():
                raise UsageError(f"--out {out} exists and is not a directory")
            old = out.with_name(f".{out.name}.old.{os.getpid()}")
            out.rename(old)
        tmp.rename(out)
        if old is not None:
            shutil.rmtree(old)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp)


def _addresses(result: PlanResult, per_network: int) -> dict[int, MavlinkAddress]:
    """Every vehicle's MAVLink address, also written into `result.summary`."""
    try:
        addresses = assign_addresses([vm.vehicle_id for vm in result.missions], per_network)
    except PlanError as exc:
        raise UsageError(str(exc)) from exc
    for v in result.summary.get("vehicles", []):
        if isinstance(v, dict) and v.get("id") in addresses:
            v.update(addresses[v["id"]].to_json())
    result.summary["networks"] = networks_summary(addresses)
    return addresses


def swarm_config_from_args(args: argparse.Namespace, cfg: PlanConfig) -> SwarmConfig:
    if args.vehicles < 1:
        raise UsageError(f"--vehicles must be >= 1, got {args.vehicles}")
    custom = None
    formation = args.formation
    if formation not in FORMATION_ORDER:
        custom, formation = load_formation_file(formation), "custom"
    obstacles = load_obstacles(args.obstacles) if args.obstacles else ()
    return SwarmConfig(
        formation=formation, custom_offsets_enu_m=custom, spacing_m=args.formation_spacing,
        heading_deg=cfg.heading_deg - 180.0, formation_plane=args.formation_plane,
        share=args.share, min_separation_m=args.min_separation, obstacles=obstacles,
        transit_speed_m_s=cfg.pen_up_speed_m_s)


def run(args: argparse.Namespace) -> int:
    try:
        cfg = config_from_args(args)
        drawing = read_drawing(args.drawing)
        show_scale = args.vehicles >= SHOW_MIN_VEHICLES and args.share == "copy"
        if args.home_layout != "grid" and not show_scale:
            raise UsageError(f"--home-layout {args.home_layout} needs the show-scale planner: "
                             f"--share copy and more than {SHOW_MIN_VEHICLES - 1} vehicles")
        if show_scale:
            with StageProgress() as progress:
                result, show = plan_show_drawing(
                    drawing, cfg, args.vehicles, swarm_config_from_args(args, cfg),
                    home_spacing_m=args.home_spacing, progress=progress,
                    home_layout=args.home_layout)
                s = result.summary
                if s.get("min_separation_m") is not None:  # the files' micrometre rounding
                    s["min_separation_m"] = round(s["min_separation_m"] - 2 * ROUNDING_BOUND_M, 6)
                s["trajectory_file_rounding_m"] = ROUNDING_BOUND_M
                write_outputs(result, cfg, Path(args.out), (), progress, show,
                              args.vehicles_per_network)
            return _report(result, args)
        if args.vehicles != 1 or args.obstacles:
            result, swarm_plan = plan_swarm_drawing(drawing, cfg, args.vehicles,
                                                    swarm_config_from_args(args, cfg),
                                                    home_spacing_m=args.home_spacing)
            trajectories = swarm_plan.trajectories
        else:
            trajectories = trajectories_for_drawing(drawing, cfg)
            result = plan_missions(trajectories, cfg)  # = mission.pipeline.plan_drawing
    except PlanError as exc:
        # PlanError is only a *virtual* subclass of DronePaintError, and `except` ignores
        # virtual subclasses: re-raise as a real GcsError so `main` maps it to exit 2.
        raise UsageError(str(exc)) from exc
    if len(trajectories) != len(result.missions):
        raise UsageError(f"internal: {len(trajectories)} trajectories for "
                         f"{len(result.missions)} missions")
    write_outputs(result, cfg, Path(args.out), trajectories,
                  per_network=args.vehicles_per_network)
    return _report(result, args)


def _report(result: PlanResult, args: argparse.Namespace) -> int:
    vehicles = result.summary["vehicles"]
    shown = vehicles if len(vehicles) < SHOW_MIN_VEHICLES else vehicles[:3]
    for v in shown:
        print(f"vehicle {v['id']}: {v['items']} items, {v['length_m']:.2f} m, "
              f"{v['duration_s']:.1f} s -> {args.out}/vehicle_{v['id']}.plan")
        bat = result.summary["checks"].get(f"vehicle_{v['id']}", {}).get("battery")
        if bat:
            print(f"  battery: flight {bat['value']:.0f} s of {bat['limit']:.0f} s usable "
                  f"({bat['endurance_s']:g} s endurance, {bat['reserve_frac']:.0%} reserve)")
    if len(shown) < len(vehicles):
        print(f"... {len(vehicles) - len(shown)} more vehicles -> {args.out}/vehicle_<id>.plan "
              f"({result.summary.get('families')} families, verification "
              f"{result.summary.get('verification')})")
    if "min_separation_m" in result.summary:
        s = result.summary
        print(f"swarm: minimum separation {s['min_separation_m']} m (limit "
              f"{s['min_separation_limit_m']} m) between vehicles {s['worst_pair']}")
    return 0
