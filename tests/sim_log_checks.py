"""Judging a flight from the simulator's own flight logs (`dronepaint sim --log DIR`), written
independently of the ground station's code: what the vehicles did, not what fly says they did.

- `lit_stroke_points(traj_csv, origin)`: the plan's lit stroke as dense WGS84-anchored points.
- `light_coverage(log_rows, stroke)`: share of the lit stroke with a light-on sample within
  `near_m`, share of light-on samples farther than `stray_m` from it, and their path error.
- `min_separation_airborne(logs)`: the closest two vehicles came while both were airborne.
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pymap3d
from scipy.spatial import cKDTree


def read_rows(path: Path) -> list[dict[str, str]]:
    with Path(path).open(newline="") as fh:
        return list(csv.DictReader(fh))


def _enu(rows, ref) -> np.ndarray:
    lat = np.array([float(r["lat_deg"]) for r in rows])
    lon = np.array([float(r["lon_deg"]) for r in rows])
    alt = np.array([float(r["alt_amsl_m"]) for r in rows])
    e, n, u = pymap3d.geodetic2enu(lat, lon, alt, *ref)
    return np.column_stack([e, n, u])


def lit_stroke_points(traj_csv: Path, spacing_m: float = 0.005) -> np.ndarray:
    """The lit segments of a plan's vehicle_<id>.trajectory.csv (ENU from the plan origin),
    resampled every `spacing_m` (M, 3)."""
    rows = read_rows(traj_csv)
    p = np.array([[float(r["x_m"]), float(r["y_m"]), float(r["z_m"])] for r in rows])
    lit = np.array([r["light_on"] == "1" for r in rows])
    out = []
    for i in range(1, len(p)):
        if lit[i] and lit[i - 1]:
            n = max(int(np.ceil(np.linalg.norm(p[i] - p[i - 1]) / spacing_m)), 1)
            out.append(p[i - 1] + np.linspace(0, 1, n + 1)[:, None] * (p[i] - p[i - 1]))
    return np.vstack(out) if out else np.empty((0, 3))


def light_coverage(log_rows, stroke_enu_m: np.ndarray, origin: tuple[float, float, float],
                   near_m: float = 0.15, stray_m: float = 0.30) -> dict:
    """From a sim flight log: the lit stroke covered by light-on samples and the strays."""
    on = [r for r in log_rows if r["light_on"] == "1" and r["armed"] == "1"]
    if not on or not len(stroke_enu_m):
        return {"coverage": 0.0, "stray_share": 1.0, "samples_on": len(on)}
    flown = _enu(on, origin)
    d_samples, _ = cKDTree(stroke_enu_m).query(flown)
    d_stroke, _ = cKDTree(flown).query(stroke_enu_m)
    return {"coverage": float(np.mean(d_stroke <= near_m)),
            "stray_share": float(np.mean(d_samples > stray_m)),
            "error_mean_m": float(d_samples.mean()), "error_max_m": float(d_samples.max()),
            "samples_on": len(on)}


def min_separation_airborne(logs: dict[int, list[dict[str, str]]],
                            origin: tuple[float, float, float], min_alt_m: float = 0.3) -> dict:
    """The smallest distance between two vehicles at the same log time (the fleet's one
    vehicle clock), counting samples where both are armed and above `min_alt_m`."""
    tracks = {}
    for vid, rows in logs.items():
        air = [r for r in rows if r["armed"] == "1" and float(r["alt_rel_home_m"]) > min_alt_m]
        if air:
            t = np.array([float(r["t_s"]) for r in air])
            tracks[vid] = (t, _enu(air, origin))
    best = {"min_m": float("inf"), "pair": None, "t_s": None}
    ids = sorted(tracks)
    for i, a in enumerate(ids):
        for b in ids[i + 1:]:
            ta, pa = tracks[a]
            tb, pb = tracks[b]
            t = np.intersect1d(np.round(ta, 2), np.round(tb, 2))
            if not len(t):
                continue
            ia = np.searchsorted(np.round(ta, 2), t)
            ib = np.searchsorted(np.round(tb, 2), t)
            d = np.linalg.norm(pa[ia] - pb[ib], axis=1)
            k = int(np.argmin(d))
            if d[k] < best["min_m"]:
                best = {"min_m": float(d[k]), "pair": (a, b), "t_s": float(t[k])}
    return best
