"""The plans `dronepaint fly` reads: `PLAN_DIR/vehicle_<id>.plan` (with the plan's light, origin
and each vehicle's verified trajectory file when there), each re-checked as `dronepaint plan`
checks it, and matched to the connected vehicles."""

from __future__ import annotations

import re
from pathlib import Path

from gcs_plugin.errors import UsageError

PLAN_RE = re.compile(r"^vehicle_(\d+)\.plan$")


def load_plans(plan_dir: Path):
    """{vehicle id: VehiclePlan} from PLAN_DIR/vehicle_<id>.plan, each with its MAVLink address
    (`mission.networks`: network 0 and the vehicle id in plans from before networks)."""
    from gcs_plugin.plan_io.trajectory_files import plan_light, plan_origin
    from gcs_plugin.swarm.flight import VehiclePlan
    from mission.errors import PlanError
    from mission.files import read_plan
    from mission.items import fence_items
    from mission.networks import address_of, by_network

    if not plan_dir.is_dir():
        raise UsageError(f"{plan_dir}: not a directory (expected the output of dronepaint plan)")
    light, origin = plan_light(plan_dir), plan_origin(plan_dir)
    plans = {}
    for f in sorted(plan_dir.iterdir()):
        m = PLAN_RE.match(f.name)
        if not m:
            continue
        try:
            pf = read_plan(f)
        except (UnicodeDecodeError, RecursionError, ValueError, TypeError) as exc:
            raise UsageError(f"{f}: not a readable .plan file ({type(exc).__name__})") from None
        vid = int(m.group(1))
        try:
            address = address_of(vid, *(pf.mavlink or (None, None)))
        except PlanError as exc:
            raise UsageError(f"{f}: {exc}") from None
        cruise = pf.cruise_speed_m_s or 1.0  # 0: not in the file (NaN stays and fails)
        check_loaded_plan(vid, pf, cruise)
        fence = ()
        if pf.fence_polygons:
            fence = fence_items(pf.fence_polygons[0])
        plans[vid] = VehiclePlan(vid, tuple(pf.items), pf.home, cruise, tuple(fence),
                                 light=light, trajectory=_trajectory_file(plan_dir, vid),
                                 plan_origin=origin, network=address.network,
                                 system_id_in_plan=address.system_id)
    if not plans:
        raise UsageError(f"{plan_dir}: no vehicle_<id>.plan files")
    if len(plans) > MAX_VEHICLES:
        raise UsageError(f"{plan_dir}: {len(plans)} plans is more than this tool flies "
                         f"({MAX_VEHICLES})")
    try:
        by_network({v: address_of(v, p.network, p.system_id) for v, p in plans.items()})
    except PlanError as exc:
        raise UsageError(f"{plan_dir}: {exc}") from None
    return dict(sorted(plans.items()))


#: plans one `fly` reads (each network holds at most 250; see mission.networks)
MAX_VEHICLES = 20000


def _trajectory_file(plan_dir: Path, vehicle_id: int):
    """The plan's verified trajectory for the vehicle, or None when the file is not there."""
    from gcs_plugin.plan_io.trajectory_files import read_trajectory_csv, trajectory_path

    f = trajectory_path(plan_dir, vehicle_id)
    return read_trajectory_csv(f) if f.is_file() else None


def check_loaded_plan(vehicle_id: int, pf, cruise_speed_m_s: float) -> dict:
    """The `dronepaint plan` safety checks that apply to a mission read from a file
    (`mission.plan_checks`: home, counts, finite numbers, commands PX4 runs, altitudes above
    home, distance from home, speeds, geofence). Raises SafetyError (exit 2) naming the vehicle
    and the item; nothing is connected before every plan passed."""
    from mission.config import SafetyLimits
    from mission.plan_checks import check_plan_items

    if vehicle_id < 1:
        raise UsageError(f"vehicle_{vehicle_id}.plan: a vehicle id is 1 or more")
    fence = pf.fence_polygons[0] if pf.fence_polygons else None
    return check_plan_items(pf.items, pf.home, SafetyLimits(), vehicle_id, cruise_speed_m_s,
                            fence)


def skip_slots(text: str | None) -> list[int]:
    """--skip-slots 2,5,151-300 → [2, 5, 151, …, 300]."""
    if not text:
        return []
    out: list[int] = []
    try:
        for part in (v.strip() for v in text.split(",")):
            if not part:
                continue
            a, _, b = part.partition("-")
            lo, hi = int(a), int(b or a)
            if lo > hi:
                raise ValueError
            out.extend(range(lo, hi + 1))
    except ValueError:
        raise UsageError(f"--skip-slots must be plan vehicle ids like 2,5,151-300, got "
                         f"{text!r}") from None
    return out


def match_plans(plans: dict, system_ids: list[int]) -> list[int]:
    """Plan id for each connected vehicle: by system id if all match, else in order."""
    if len(system_ids) > len(plans):
        raise UsageError(f"{len(system_ids)} vehicles but only {len(plans)} plans")
    if len(set(system_ids)) == len(system_ids) and all(s in plans for s in system_ids):
        return list(system_ids)
    return list(plans)[: len(system_ids)]
