"""Timed trajectory files: `vehicle_<id>.trajectory.csv` in a plan directory.

`dronepaint plan` writes each vehicle's verified timed trajectory next to its .plan file:
columns `t_s,x_m,y_m,z_m,light_on,r,g,b` — seconds from the swarm's common start, ENU metres
from the plan origin (`--origin`, the same frame for every vehicle), the pen state (0/1) and
the light colour (0..255). `dronepaint fly` re-checks the separation between vehicles on them
before uploading (`recheck_separation`), and the Crazyflie path flies them as they are.
"""

from __future__ import annotations

import csv
import json
import math
import re
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from gcs_plugin.errors import WorldMismatch
from mission.config import LightConfig
from mission.errors import MissionFileError
from mission.model import GeoPoint, Trajectory

TRAJ_RE = re.compile(r"^vehicle_(\d+)\.trajectory\.csv$")
COLUMNS = ["t_s", "x_m", "y_m", "z_m", "light_on", "r", "g", "b"]


def trajectory_path(plan_dir: str | Path, vehicle_id: int) -> Path:
    return Path(plan_dir) / f"vehicle_{int(vehicle_id)}.trajectory.csv"


def write_trajectory_csv(path: str | Path, traj: Trajectory) -> None:
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(COLUMNS)
        for t, p, on, c in zip(traj.t_s, traj.pos_enu_m, traj.light_on, traj.color_rgb,
                               strict=True):  # fmt: skip
            w.writerow([repr(float(t)), *(repr(float(v)) for v in p), int(on),
                        *(round(v) for v in c)])  # fmt: skip


def read_trajectory_csv(path: str | Path) -> Trajectory:
    rows = []
    with open(path, newline="") as f:
        r = csv.reader(f)
        header = next(r, None)
        if header != COLUMNS:
            raise MissionFileError(f"{path}: header must be {','.join(COLUMNS)}, got {header}")
        for n, row in enumerate(r, start=2):
            if len(row) != len(COLUMNS):
                raise MissionFileError(f"{path}:{n}: expected {len(COLUMNS)} columns")
            try:
                rows.append([float(v) for v in row])
            except ValueError:
                raise MissionFileError(f"{path}:{n}: not a number in {row}") from None
    if len(rows) < 2:
        raise MissionFileError(f"{path}: needs at least 2 samples")
    a = np.array(rows)
    if not np.all(np.isfinite(a)):
        raise MissionFileError(f"{path}: values must be finite")
    if np.any(np.diff(a[:, 0]) <= 0):
        raise MissionFileError(f"{path}: t_s must increase strictly")
    return Trajectory(t_s=a[:, 0], pos_enu_m=a[:, 1:4], light_on=a[:, 4] > 0.5,
                      color_rgb=a[:, 5:8])


def _plan_summary(plan_dir: str | Path) -> dict:
    """summary.json of a plan directory ({} when missing or unreadable: older plans)."""
    try:
        d = json.loads((Path(plan_dir) / "summary.json").read_text())
    except (OSError, ValueError):
        return {}
    return d if isinstance(d, dict) else {}


def plan_light(plan_dir: str | Path) -> LightConfig:
    """The light settings the plan was made with (summary.json config.light), else the
    default (DO_SET_ACTUATOR set 1 on output 9). PlanError when they are malformed."""
    cfg = _plan_summary(plan_dir).get("config")
    light = cfg.get("light") if isinstance(cfg, dict) else None
    return LightConfig.from_json(light) if isinstance(light, dict) else LightConfig()


def plan_origin(plan_dir: str | Path) -> GeoPoint | None:
    """The plan's ENU origin (`--origin`, summary.json config.origin): the frame of its
    trajectory files. None when the summary does not say."""
    cfg = _plan_summary(plan_dir).get("config")
    o = cfg.get("origin") if isinstance(cfg, dict) else None
    try:
        lat, lon, alt = (float(v) for v in o)
    except (TypeError, ValueError):
        return None
    return GeoPoint(lat, lon, alt) if all(map(math.isfinite, (lat, lon, alt))) else None


def plan_separation_limit_m(plan_dir: str | Path, default_m: float) -> float:
    """The minimum separation the plan was verified with (summary.json's
    `min_separation_limit_m`), else `default_m`."""
    f = Path(plan_dir) / "summary.json"
    try:
        limit = json.loads(f.read_text()).get("min_separation_limit_m")
    except (OSError, ValueError, AttributeError):
        return float(default_m)
    return float(limit) if isinstance(limit, int | float) and limit >= 0 else float(default_m)


def recheck_separation(plan_dir: str | Path, vehicle_ids: Sequence[int],
                       min_separation_m: float | None = None) -> dict | None:
    """Re-verify the separation between the vehicles about to fly, on their trajectory files.

    Runs when 2+ vehicles fly; a missing `vehicle_<id>.trajectory.csv` is `WorldMismatch`
    (exit 2: never a silent pass); raises `mission.errors.SeparationError` (vehicles, time,
    distance) on a violation. The limit is
    `min_separation_m`, else the plan's own (summary.json), else the outdoor 1.5 m. Returns
    {"vehicles": ids checked, "missing": ids without a file, "min_separation_m",
    "limit_m"}, or None when fewer than two files are there.
    """
    from mission.separation import OUTDOOR_MIN_SEPARATION_M, check_separation

    ids = [int(i) for i in vehicle_ids]
    have = [i for i in ids if trajectory_path(plan_dir, i).is_file()]
    if len(ids) < 2:
        return None
    if len(have) < len(ids):
        raise WorldMismatch(
            f"{plan_dir}: no verified trajectory (vehicle_<id>.trajectory.csv) for vehicles "
            f"{[i for i in ids if i not in have]}: the separation of what will be flown cannot "
            f"be checked; re-plan with dronepaint plan. Nothing was uploaded or armed.")
    limit = (plan_separation_limit_m(plan_dir, OUTDOOR_MIN_SEPARATION_M)
             if min_separation_m is None else float(min_separation_m))
    trajs = [read_trajectory_csv(trajectory_path(plan_dir, i)) for i in have]
    rep = check_separation(trajs, limit, vehicle_ids=have)
    return {"vehicles": have, "missing": [i for i in ids if i not in have],
            "min_separation_m": round(float(rep.min_separation_m), 4), "limit_m": limit}
