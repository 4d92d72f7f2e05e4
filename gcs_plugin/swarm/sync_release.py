"""Mission mode in lockstep: the ground station releases the swarm from each release point
together (`mission.sync_points`, proven by `mission.sync_epochs`).

Every vehicle's mission stops at its release points (a NAV_WAYPOINT holding `RELEASE_HOLD_S`).
`SyncReleaser.run()` follows each link's mission progress and position; when every vehicle has
release point k as its current item and stands within `radii_m[k]` of it (the radius the epochs
were proven with), it sends MISSION_SET_CURRENT (the item after it) to all of them at once, and
waits for release point k+1. It releases nobody while a vehicle is not flying (held by a guard
or the operator, dropped, failed, low battery): the others wait at their release points, which
the proof covers for as long as it takes. A release that is neither acknowledged nor seen in
the vehicle's mission progress is sent again (a vehicle left standing at its release point is
still inside the epoch the others are in). A vehicle that moves on from a release point it was
not released from (its hold ended, a mode change), or one still not released after
`RELEASE_ATTEMPTS`, trips the swarm-wide hold (`trip(reason)`, once). What it saw (releases,
their spread, the waits, the vehicles sent a release again) goes to the flight summary
(`to_json`).
"""

from __future__ import annotations

import asyncio
import math
import time
from collections.abc import Callable, Mapping, Sequence

import pymap3d

from gcs_plugin.errors import DRONEPAINT_ERRORS
from gcs_plugin.links.base import VehicleLink
from gcs_plugin.swarm.separation_guard import Trip, TripOnce

#: how often a release is sent to a vehicle that neither acknowledged it nor moved on
RELEASE_ATTEMPTS = 4


class SyncReleaser:
    """See the module doc. `release_seqs`: name → item seqs of its release points in flight
    order (the same count for every vehicle); `release_points`: name → their (lat, lon, alt
    AMSL); `can_release(name)`: whether the vehicle is flying (released only if all are)."""

    def __init__(self, links: Mapping[str, VehicleLink], vehicle_ids: Mapping[str, int],
                 release_seqs: Mapping[str, Sequence[int]],
                 release_points: Mapping[str, Sequence[tuple[float, float, float]]],
                 radii_m: Sequence[float], trip: Trip, *,
                 can_release: Callable[[str], bool] | None = None,
                 clock: Callable[[], float] = time.time, command_timeout_s: float = 3.0) -> None:
        counts = {len(s) for s in release_seqs.values()} | {len(radii_m)}
        if len(counts) > 1 or any(len(release_points[n]) != len(s)
                                  for n, s in release_seqs.items()):
            raise ValueError(f"every vehicle needs the same release points, got {counts}")
        self.links = {n: links[n] for n in release_seqs}
        self.ids, self.radii_m = dict(vehicle_ids), [float(r) for r in radii_m]
        self.seqs = {n: list(s) for n, s in release_seqs.items()}
        self.points = {n: list(p) for n, p in release_points.items()}
        self.count = counts.pop() if counts else 0
        self.can_release = can_release or (lambda _name: True)
        self._trip, self._clock, self.command_timeout_s = TripOnce(trip), clock, command_timeout_s
        self.k = 0                                  # the release point everyone heads for
        self._current: dict[str, int] = {}
        self._dist: dict[str, float] = {}
        self._first_at: float | None = None         # first vehicle within the radius of k
        self._arrived_at: dict[str, float] = {}      # when each came within it
        self._changed = asyncio.Event()
        self.releases: list[dict] = []

    @property
    def tripped(self) -> str | None:
        return self._trip.reason

    async def _watch_progress(self, name: str) -> None:
        async for pr in self.links[name].mission_progress():
            self._current[name] = pr.current
            self._changed.set()

    async def _watch_position(self, name: str) -> None:
        async for p in self.links[name].positions():
            if self.k >= self.count or p.lat_deg is None or p.alt_amsl_m is None:
                continue
            lat, lon, alt = self.points[name][self.k]
            e, n, u = pymap3d.geodetic2enu(p.lat_deg, p.lon_deg, p.alt_amsl_m, lat, lon, alt)
            self._dist[name] = math.sqrt(e * e + n * n + u * u)
            self._changed.set()

    def arrived(self, name: str) -> bool:
        """At release point k: it is the current item and the vehicle within the radius."""
        return (self._current.get(name) == self.seqs[name][self.k]
                and self._dist.get(name, math.inf) <= self.radii_m[self.k])

    async def step(self) -> None:
        """Check the swarm against release point k; release it when every vehicle is there."""
        if self.tripped or self.k >= self.count:
            return
        for name in self.links:
            seq = self.seqs[name][self.k]
            if self._current.get(name, -1) > seq:
                await self._trip(f"vehicle {self.ids[name]} moved on from release point "
                                 f"{self.k + 1} (item {seq}) before the swarm was released")
                return
        arrived = [n for n in self.links if self.arrived(n)]
        if arrived and self._first_at is None:
            self._first_at = self._clock()
        for n in arrived:
            self._arrived_at.setdefault(n, self._clock())
        if len(arrived) == len(self.links) and all(self.can_release(n) for n in self.links):
            await self._release()

    async def _release(self) -> None:
        """Release every vehicle from release point k. A vehicle counts as released when the
        command was acknowledged or its mission progress moved past the point; one that is not
        is sent the release again (`RELEASE_ATTEMPTS` in all): until then it stands at its
        release point, inside the piece of the epoch the others are in (the proof covers it);
        after that, the swarm-wide hold trips."""
        k, t0 = self.k, self._clock()
        self.k += 1                  # from now on the vehicles head for the next point
        self._dist.clear()
        sent: dict[str, float] = {}

        async def one(name: str) -> None:
            sent.setdefault(name, self._clock())
            await self.links[name].set_mission_current(self.seqs[name][k] + 1,
                                                       self.command_timeout_s)

        pending, errors, resent = list(self.links), {}, set()
        for _ in range(RELEASE_ATTEMPTS):
            res = await asyncio.gather(*(one(n) for n in pending), return_exceptions=True)
            errors = {n: r for n, r in zip(pending, res, strict=True)
                      if isinstance(r, BaseException)}
            for r in errors.values():
                if not isinstance(r, DRONEPAINT_ERRORS):
                    raise r
            pending = [n for n in errors if self._current.get(n, -1) <= self.seqs[n][k]]
            resent |= set(pending)
            if not pending:
                break
        self.releases.append({"point": k + 1, "t_s": round(t0, 3),
                              "spread_s": round(max(sent.values()) - min(sent.values()), 4),
                              "took_s": round(self._clock() - t0, 4),
                              "waited_s": round(t0 - (self._first_at or t0), 3),
                              "last": self.ids[max(self._arrived_at, key=self._arrived_at.get)]
                              if self._arrived_at else None,
                              "resent": sorted(self.ids[n] for n in resent)})
        self._first_at = None
        self._arrived_at = {}
        if pending:
            n = pending[0]
            await self._trip(f"vehicle {self.ids[n]} was not released from release point "
                             f"{k + 1} ({RELEASE_ATTEMPTS} attempts): {errors[n]}")

    async def _loop(self) -> None:
        while self.k < self.count and not self.tripped:
            await self._changed.wait()
            self._changed.clear()
            await self.step()

    async def run(self) -> None:
        """Until every release point is passed, a trip, or cancelled."""
        watchers = [asyncio.create_task(w(name)) for name in self.links
                    for w in (self._watch_progress, self._watch_position)]
        try:
            await self._loop()
        finally:
            for t in watchers:
                t.cancel()
            await asyncio.gather(*watchers, return_exceptions=True)

    def to_json(self) -> dict:
        waits = [r["waited_s"] for r in self.releases]
        return {"release_points": self.count, "released": len(self.releases),
                "radii_m": sorted(set(self.radii_m)),
                "release_spread_max_s": max((r["spread_s"] for r in self.releases),
                                            default=None),
                "waited_total_s": round(sum(waits), 3) if waits else None,
                "waited_max_s": max(waits, default=None),
                "resent": sorted({i for r in self.releases for i in r["resent"]}),
                "releases": [{k: r[k] for k in ("point", "waited_s", "last", "took_s")}
                             for r in self.releases],
                "tripped": self.tripped}
