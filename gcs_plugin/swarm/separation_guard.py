"""The swarm-wide live guard: one monitor on every vehicle's telemetry that holds the whole
swarm when two vehicles close below the verified minimum less a buffer, or when a vehicle drifts
from the timing its mission was verified on by more than the verified lag.

`SeparationGuard.run()` consumes each link's position stream (any rate) and checks all pairs at
`rate_hz` (≥ 5 Hz; default 10) in one ENU frame (pymap3d), with a k-d tree
(`scipy.spatial.cKDTree.query_pairs`), counting only fresh positions (≤ `stale_s` old) of
pairs where at least one vehicle is airborne. `ScheduleGuard.run()` follows each link's mission
progress against the planned time of each waypoint (s from the common start) and trips when
two vehicles drift apart in time by more than the verified lag. The first breach
calls `trip(reason)` once: the caller holds every vehicle and applies its policy. Both record
what they saw (`closest_m`, `worst_lag_s`) for the flight summary.
"""

from __future__ import annotations

import asyncio
import math
import time
from collections.abc import Awaitable, Callable, Mapping

import numpy as np
import pymap3d
from scipy.spatial import cKDTree

from gcs_plugin.links.base import VehicleLink

Trip = Callable[[str], Awaitable[None]]


class _Once:
    """Calls `trip` for the first reason only; later breaches are only recorded."""

    def __init__(self, trip: Trip) -> None:
        self._trip, self.reason = trip, None

    async def __call__(self, reason: str) -> None:
        if self.reason is None:
            self.reason = reason
            await self._trip(reason)


class SeparationGuard:
    """See the module doc. `links`: name → link; `vehicle_ids`: name → plan id (messages)."""

    def __init__(self, links: Mapping[str, VehicleLink], vehicle_ids: Mapping[str, int],
                 min_separation_m: float, buffer_m: float, trip: Trip, *,
                 rate_hz: float = 10.0, stale_s: float = 1.0, airborne_m: float = 0.5,
                 clock: Callable[[], float] = time.time) -> None:
        if not rate_hz >= 5.0:
            raise ValueError(f"the separation guard checks at >= 5 Hz, not {rate_hz}")
        self.links, self.ids = dict(links), dict(vehicle_ids)
        self.limit_m = float(min_separation_m) - float(buffer_m)
        self.rate_hz, self.stale_s, self.airborne_m = rate_hz, stale_s, airborne_m
        self._trip, self._clock = _Once(trip), clock
        self._latest: dict[str, tuple[float, float, float, float, float]] = {}
        self.closest_m = math.inf
        self.closest_pair: tuple[int, int] | None = None
        self.checks = 0

    @property
    def tripped(self) -> str | None:
        return self._trip.reason

    async def _watch(self, name: str) -> None:
        async for p in self.links[name].positions():
            if p.lat_deg is None or p.alt_amsl_m is None or not math.isfinite(p.lat_deg):
                continue
            rel = p.alt_rel_home_m if p.alt_rel_home_m is not None else math.inf
            self._latest[name] = (self._clock(), p.lat_deg, p.lon_deg, p.alt_amsl_m, rel)

    def check(self) -> tuple[float, tuple[str, str] | None]:
        """The closest fresh pair now (distance m, names); inf/None with fewer than two."""
        now = self._clock()
        fresh = {n: v for n, v in self._latest.items() if now - v[0] <= self.stale_s}
        if len(fresh) < 2:
            return math.inf, None
        names = list(fresh)
        lat, lon, alt, rel = (np.array([fresh[n][k] for n in names]) for k in (1, 2, 3, 4))
        e, n_, u = pymap3d.geodetic2enu(lat, lon, alt, lat[0], lon[0], alt[0])
        pts = np.column_stack([e, n_, u])
        air = rel > self.airborne_m
        radius = max(self.limit_m, 0.0) + 10.0   # report the closest within 10 m of the limit
        best, pair = math.inf, None
        for i, j in cKDTree(pts).query_pairs(radius):
            if not (air[i] or air[j]):
                continue
            d = float(np.linalg.norm(pts[i] - pts[j]))
            if d < best:
                best, pair = d, (names[i], names[j])
        return best, pair

    async def _loop(self) -> None:
        while True:
            d, pair = self.check()
            self.checks += 1
            if pair is not None and d < self.closest_m:
                self.closest_m, self.closest_pair = d, (self.ids[pair[0]], self.ids[pair[1]])
            if pair is not None and d < self.limit_m:
                a, b = self.ids[pair[0]], self.ids[pair[1]]
                await self._trip(f"vehicles {a} and {b} closed to {d:.2f} m (guard limit "
                                 f"{self.limit_m:.2f} m = minimum separation less the buffer)")
            await asyncio.sleep(1.0 / self.rate_hz)

    async def run(self) -> None:
        """Until cancelled."""
        async with asyncio.TaskGroup() as tg:
            for name in self.links:
                tg.create_task(self._watch(name))
            tg.create_task(self._loop())

    def to_json(self) -> dict:
        return {"limit_m": round(self.limit_m, 3), "rate_hz": self.rate_hz,
                "closest_m": None if math.isinf(self.closest_m) else round(self.closest_m, 3),
                "closest_pair": list(self.closest_pair) if self.closest_pair else None,
                "checks": self.checks, "tripped": self.tripped}


class ScheduleGuard:
    """Mission mode: `planned_s` name → {mission item seq: planned time (s from the start)} of
    each waypoint. The mission was verified for vehicles whose timings differ by at most `lag_s`
    (`mission.lagged_separation` compares points whose model times are within the lag). From
    MAVSDK's mission progress alone, a vehicle that has reached waypoint k is at model time
    >= plan(k), and one that has not reached waypoint j yet is at model time < plan(j); so the
    guard trips when some vehicle has reached a waypoint planned more than `lag_s` after the
    next waypoint another one has not reached: provably out of the verified timing, whatever
    the clocks (a lag the whole swarm shares, PX4 flying 10 % faster or a sped-up simulator,
    keeps their relative timing) and without false alarms between waypoints. A vehicle that
    has not reached any waypoint is at model time >= 0; a finished one holds where verified."""

    def __init__(self, links: Mapping[str, VehicleLink], vehicle_ids: Mapping[str, int],
                 planned_s: Mapping[str, Mapping[int, float]], lag_s: float, trip: Trip, *,
                 start_unix_s: float | None = None, clock: Callable[[], float] = time.time,
                 poll_s: float = 0.2, is_active: Callable[[str], bool] | None = None) -> None:
        self.links, self.ids, self.lag_s = dict(links), dict(vehicle_ids), float(lag_s)
        # which vehicles count (e.g. not one the drop-out policy already handles)
        self.is_active = is_active or (lambda _name: True)
        self.planned = {n: dict(sorted(p.items())) for n, p in planned_s.items()}
        self.start, self._clock, self.poll_s = start_unix_s, clock, poll_s
        self._trip = _Once(trip)
        self._reached: dict[str, int] = {n: -1 for n in self.planned}
        self.worst_spread_s = 0.0

    @property
    def tripped(self) -> str | None:
        return self._trip.reason

    async def _watch(self, name: str) -> None:
        async for pr in self.links[name].mission_progress():
            done = [s for s in self.planned.get(name, {}) if s < pr.current]
            if done and done[-1] > self._reached[name]:
                self._reached[name] = done[-1]
                await self.check()

    def bounds_s(self) -> dict[str, tuple[float, float]]:
        """Each active vehicle's model time bounds (s): (>= the planned time of the last
        waypoint reached, < the planned time of the next one; inf when finished)."""
        out = {}
        for name, plan in self.planned.items():
            if not self.is_active(name) or not plan:
                continue
            seq = self._reached[name]
            lo = plan.get(seq, 0.0)
            nxt = [plan[s] for s in plan if s > seq]
            out[name] = (lo, nxt[0] if nxt else math.inf)
        return out

    async def check(self) -> None:
        b = self.bounds_s()
        if len(b) < 2:
            return
        ahead = max(b, key=lambda n: b[n][0])
        behind = min((n for n in b if n != ahead), key=lambda n: b[n][1])
        spread = b[ahead][0] - b[behind][1]
        self.worst_spread_s = max(self.worst_spread_s, spread)
        if spread > self.lag_s:
            await self._trip(
                f"vehicle {self.ids[behind]} is more than {spread:.1f} s behind vehicle "
                f"{self.ids[ahead]} on the timing their missions were verified on (it has not "
                f"reached what it should have by then; tolerance {self.lag_s:g} s)")

    async def run(self) -> None:
        async with asyncio.TaskGroup() as tg:
            for name in self.planned:
                tg.create_task(self._watch(name))

    def to_json(self) -> dict:
        return {"lag_s": self.lag_s, "worst_spread_s": round(max(self.worst_spread_s, 0.0), 3),
                "tripped": self.tripped}
