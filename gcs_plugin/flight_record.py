"""Flight records: telemetry of one vehicle as CSV rows, and deviation of the flown path.

`FlightRecorder(link).run()` consumes the link's position, velocity, status and mission-progress
streams and keeps one row per position sample (with the latest of the others). `write_csv`
writes them; columns (units in the names; ENU from the link's ENU origin, i.e. the plan origin):

    t_unix_s, lat_deg, lon_deg, alt_amsl_m, alt_rel_home_m, east_m, north_m, up_m,
    vel_east_m_s, vel_north_m_s, vel_up_m_s, flight_mode, armed, in_air, light_on,
    mission_current, mission_total

`deviation_stats` is the distance of each flown point from the planned path (a polyline in ENU):
mean, max and RMS in metres.
"""

from __future__ import annotations

import asyncio
import csv
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gcs_plugin.links.base import VehicleLink

COLUMNS = ("t_unix_s", "lat_deg", "lon_deg", "alt_amsl_m", "alt_rel_home_m", "east_m", "north_m",
           "up_m", "vel_east_m_s", "vel_north_m_s", "vel_up_m_s", "flight_mode", "armed", "in_air",
           "light_on", "mission_current", "mission_total")


@dataclass(frozen=True)
class DeviationStats:
    """Distance of flown samples from the planned path, metres."""

    n_samples: int
    mean_m: float
    max_m: float
    rmse_m: float


def polyline_distance_m(points_m: np.ndarray, path_m: np.ndarray) -> np.ndarray:
    """Distance of each of `points_m` (M, 3) from the polyline `path_m` (N, 3), metres."""
    pts = np.asarray(points_m, dtype=float).reshape(-1, 3)
    path = np.asarray(path_m, dtype=float).reshape(-1, 3)
    if len(path) == 0:
        raise ValueError("planned path is empty")
    if len(path) == 1:
        return np.linalg.norm(pts - path[0], axis=1)
    a, b = path[:-1], path[1:]
    ab = b - a                                               # (S, 3)
    len2 = np.einsum("ij,ij->i", ab, ab)
    len2 = np.where(len2 > 0, len2, 1.0)
    out = np.empty(len(pts))
    for start in range(0, len(pts), 2048):                   # bounded memory: chunk the points
        p = pts[start:start + 2048, None, :]                 # (m, 1, 3)
        t = np.clip(np.einsum("msk,sk->ms", p - a[None], ab) / len2, 0.0, 1.0)
        closest = a[None] + t[..., None] * ab[None]
        out[start:start + 2048] = np.linalg.norm(p - closest, axis=2).min(axis=1)
    return out


def deviation_stats(flown_m: np.ndarray, path_m: np.ndarray) -> DeviationStats:
    flown = np.asarray(flown_m, dtype=float).reshape(-1, 3)
    if len(flown) == 0:
        return DeviationStats(0, math.nan, math.nan, math.nan)
    d = polyline_distance_m(flown, path_m)
    return DeviationStats(len(d), float(d.mean()), float(d.max()), float(np.sqrt((d ** 2).mean())))


class FlightRecorder:
    """Records one link's telemetry until cancelled (run it as a task)."""

    def __init__(self, link: VehicleLink) -> None:
        self.link = link
        self.rows: list[dict] = []
        self._vel = (math.nan, math.nan, math.nan)
        self._status = None
        self._progress = None

    async def run(self) -> None:
        async with asyncio.TaskGroup() as tg:
            tg.create_task(self._velocities())
            tg.create_task(self._statuses())
            tg.create_task(self._progresses())
            tg.create_task(self._positions())

    async def _velocities(self) -> None:
        async for v in self.link.velocities():
            self._vel = v.vel_enu_m_s

    async def _statuses(self) -> None:
        async for s in self.link.statuses():
            self._status = s

    async def _progresses(self) -> None:
        async for p in self.link.mission_progress():
            self._progress = p

    async def _positions(self) -> None:
        async for p in self.link.positions():
            enu = p.pos_enu_m or (math.nan, math.nan, math.nan)
            st, pr = self._status, self._progress
            self.rows.append({
                "t_unix_s": p.t_s, "lat_deg": p.lat_deg, "lon_deg": p.lon_deg,
                "alt_amsl_m": p.alt_amsl_m, "alt_rel_home_m": p.alt_rel_home_m,
                "east_m": enu[0], "north_m": enu[1], "up_m": enu[2],
                "vel_east_m_s": self._vel[0], "vel_north_m_s": self._vel[1],
                "vel_up_m_s": self._vel[2],
                "flight_mode": st.flight_mode if st else "", "armed": int(st.armed) if st else "",
                "in_air": int(st.in_air) if st else "", "light_on": int(st.light_on) if st else "",
                "mission_current": pr.current if pr else "",
                "mission_total": pr.total if pr else "",
            })

    def enu_between(self, t0_s: float | None = None, t1_s: float | None = None) -> np.ndarray:
        """Flown ENU positions (M, 3) with t0_s <= t <= t1_s (Unix seconds)."""
        sel = [(r["east_m"], r["north_m"], r["up_m"]) for r in self.rows
               if (t0_s is None or r["t_unix_s"] >= t0_s)
               and (t1_s is None or r["t_unix_s"] <= t1_s)]
        arr = np.array(sel, dtype=float).reshape(-1, 3)
        return arr[np.all(np.isfinite(arr), axis=1)]

    def write_csv(self, path: Path) -> None:
        path = Path(path)
        tmp = path.with_suffix(path.suffix + ".tmp")
        with tmp.open("w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=COLUMNS)
            w.writeheader()
            for r in self.rows:
                w.writerow({k: (f"{v:.10g}" if isinstance(v, float) else v) for k, v in r.items()})
        tmp.replace(path)
