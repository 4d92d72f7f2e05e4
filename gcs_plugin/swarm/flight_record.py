"""Flight records: telemetry of one vehicle as CSV rows, and deviation of the flown path.

`FlightRecorder(link, csv_path=...).run()` consumes the link's position, velocity, status and
mission-progress streams and keeps one row per position sample (with the latest of the others).
With `csv_path` every row is appended to the CSV as it happens: the file is line-buffered (each
row reaches the OS when written) and fsync'ed at least every `fsync_every_s` (1 s) and when the
recorder stops, so a ground station killed with `kill -9` leaves a valid CSV up to that moment
(at worst the last second is lost by a power cut, not by a crash). `write_csv` writes the rows
kept in memory in one go (atomic replace). Columns (units in the names; ENU from the link's ENU
origin, i.e. the plan origin):

    t_unix_s, lat_deg, lon_deg, alt_amsl_m, alt_rel_home_m, east_m, north_m, up_m,
    vel_east_m_s, vel_north_m_s, vel_up_m_s, flight_mode, armed, in_air, light_on,
    mission_current, mission_total

`deviation_stats` is the distance of each flown point from the planned path (a polyline in ENU,
`mission.polyline`): mean, max and RMS in metres.
"""

from __future__ import annotations

import asyncio
import contextlib
import csv
import math
import os
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gcs_plugin.links.base import VehicleLink
from mission.polyline import distance_to_polyline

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


def deviation_stats(flown_m: np.ndarray, path_m: np.ndarray) -> DeviationStats:
    flown = np.asarray(flown_m, dtype=float).reshape(-1, 3)
    if len(flown) == 0:
        return DeviationStats(0, math.nan, math.nan, math.nan)
    d = distance_to_polyline(flown, np.asarray(path_m, dtype=float).reshape(-1, 3))
    return DeviationStats(len(d), float(d.mean()), float(d.max()), float(np.sqrt((d ** 2).mean())))


@dataclass(frozen=True)
class LinkQuality:
    """Telemetry as the ground station received it: position samples, their mean rate and the
    longest silence between two of them (MAVSDK exposes no lost-packet counter: gaps are what
    the ground station can measure)."""

    position_samples: int
    rate_hz: float | None
    max_gap_s: float | None


def _fmt(v):
    return f"{v:.15g}" if isinstance(v, float) else v  # .15g: Unix time to 10 us


class FlightRecorder:
    """Records one link's telemetry until cancelled (run it as a task); streams it to
    `csv_path` when given (see the module docstring)."""

    def __init__(self, link: VehicleLink, csv_path: Path | None = None, *,
                 fsync_every_s: float = 1.0,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.link = link
        self.rows: list[dict] = []
        self.csv_path = Path(csv_path) if csv_path is not None else None
        self._fsync_every_s = fsync_every_s
        self._pending_sync: asyncio.Future | None = None
        self._clock = clock
        self._fh = None
        self._writer = None
        self._last_sync = -math.inf
        self._max_gap_s: float | None = None
        self._vel = (math.nan, math.nan, math.nan)
        self._status = None
        self._progress = None

    def _open(self) -> None:
        if self.csv_path is None or self._fh is not None:
            return
        self.csv_path.parent.mkdir(parents=True, exist_ok=True)
        self._fh = self.csv_path.open("w", newline="", buffering=1)
        self._writer = csv.DictWriter(self._fh, fieldnames=COLUMNS, lineterminator="\n")
        self._writer.writeheader()
        self._sync(force=True)

    def _sync(self, force: bool = False) -> None:
        """Flush, and fsync at most every `fsync_every_s`: in the flight, on a worker thread
        (an fsync can block for tens of milliseconds, and the event loop also streams the
        offboard setpoints); forced (open, close) right here."""
        now = self._clock()
        if self._fh is not None and (force or now - self._last_sync >= self._fsync_every_s):
            self._fh.flush()
            fd = self._fh.fileno()
            loop = _running_loop()
            if force or loop is None:
                os.fsync(fd)
            elif self._pending_sync is None or self._pending_sync.done():
                self._pending_sync = loop.run_in_executor(None, _fsync_quiet, fd)
            self._last_sync = now

    def close(self) -> None:
        """Flush, fsync and close the streamed CSV (idempotent)."""
        if self._fh is not None:
            if self._pending_sync is not None and not self._pending_sync.done():
                self._pending_sync.cancel()
            self._sync(force=True)
            self._fh.close()
            self._fh = None

    def link_quality(self) -> LinkQuality:
        n = len(self.rows)
        span = (self.rows[-1]["t_unix_s"] - self.rows[0]["t_unix_s"]) if n >= 2 else 0.0
        return LinkQuality(n, (n - 1) / span if span > 0 else None, self._max_gap_s)

    async def run(self) -> None:
        self._open()
        try:
            async with asyncio.TaskGroup() as tg:
                tg.create_task(self._velocities())
                tg.create_task(self._statuses())
                tg.create_task(self._progresses())
                tg.create_task(self._positions())
        finally:
            self.close()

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
            if self.rows:
                gap = p.t_s - self.rows[-1]["t_unix_s"]
                self._max_gap_s = max(self._max_gap_s or 0.0, gap)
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
            if self._writer is not None:
                self._writer.writerow({k: _fmt(v) for k, v in self.rows[-1].items()})
                self._sync()

    def reported_light_runs(self, t0_s: float | None = None, t1_s: float | None = None,
                            min_samples: int = 3) -> list[tuple[float, float, np.ndarray]]:
        """The painted runs as the vehicle reported them: (first, last Unix s, ENU (M, 3)) of
        every stretch of consecutive samples with `light_on` = 1 (the light output the vehicle
        reports), between t0_s and t1_s; runs shorter than `min_samples` are dropped."""
        runs: list[tuple[float, float, np.ndarray]] = []
        cur: list[dict] = []

        def close() -> None:
            pts = np.array([(r["east_m"], r["north_m"], r["up_m"]) for r in cur], dtype=float)
            pts = pts.reshape(-1, 3)
            pts = pts[np.all(np.isfinite(pts), axis=1)]
            if len(pts) >= min_samples:
                runs.append((cur[0]["t_unix_s"], cur[-1]["t_unix_s"], pts))

        for r in self.rows:
            if (t0_s is not None and r["t_unix_s"] < t0_s) or \
                    (t1_s is not None and r["t_unix_s"] > t1_s):
                continue
            if r["light_on"] == 1:
                cur.append(r)
            elif cur:
                close()
                cur = []
        if cur:
            close()
        return runs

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
                w.writerow({k: _fmt(v) for k, v in r.items()})
        tmp.replace(path)


def _running_loop() -> asyncio.AbstractEventLoop | None:
    try:
        return asyncio.get_running_loop()
    except RuntimeError:
        return None


def _fsync_quiet(fd: int) -> None:
    """fsync on a worker thread; a file closed meanwhile is no error (close fsyncs itself)."""
    with contextlib.suppress(OSError, ValueError):
        os.fsync(fd)
