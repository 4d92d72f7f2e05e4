"""Live following (the paper's free-form trajectory control): the swarm follows a moving pen.

An async source yields `CanvasPoint`s (the operator's hand on the canvas, later). Each vehicle
flies to the point mapped into ENU (`mission.canvas.canvas_to_enu`) plus its formation offset,
by offboard position + velocity setpoints at `rate_hz`. Every setpoint is

1. clamped into the geofence (`FenceENU`: a polygon in east/north plus an up range, shrunk by
   `margin_m`), then
2. rate-limited: it moves at most `max_speed_m_s * dt` from the previous setpoint, so a jumpy hand
   never commands more than the speed limit (the velocity feed-forward is that step / dt).

When the source stops (ends, yields None, or is silent for `source_timeout_s`: the hand is lost),
every vehicle is put into hold and `run` returns, saying why.
"""

from __future__ import annotations

import asyncio
import contextlib
import time
from collections.abc import AsyncIterator, Callable, Sequence
from dataclasses import dataclass

import numpy as np

from gcs_plugin.errors import LinkError, UsageError
from gcs_plugin.links.base import PositionSample, VehicleLink
from mission.canvas import canvas_to_enu


@dataclass(frozen=True)
class CanvasPoint:
    """A pen position: canvas metres (x right, y up, z toward the audience) at `t_s`."""

    t_s: float
    pos_canvas_m: tuple[float, float, float]


@dataclass(frozen=True)
class FenceENU:
    """A geofence in ENU: polygon vertices `polygon_en_m` (K, 2) east/north and an up range."""

    polygon_en_m: tuple[tuple[float, float], ...]
    min_up_m: float
    max_up_m: float
    margin_m: float = 0.5

    def contains(self, p_enu_m) -> bool:
        return bool(np.allclose(self.clamp(p_enu_m), p_enu_m, atol=1e-9))

    def clamp(self, p_enu_m) -> np.ndarray:
        """The nearest point to p inside the fence shrunk by margin_m (p itself when inside)."""
        p = np.asarray(p_enu_m, dtype=float).copy()
        lo, hi = self.min_up_m + self.margin_m, self.max_up_m - self.margin_m
        p[2] = min(max(p[2], lo), hi)
        poly = np.asarray(self.polygon_en_m, dtype=float)
        xy = p[:2].copy()
        # Project onto the nearest edge and step inward by the margin; near a vertex one step
        # can land on the neighbouring edge, so repeat (a few steps suffice for a convex fence).
        for _ in range(8):
            d, q, inward = _edge_distance(xy, poly)
            if _inside(xy, poly) and d >= self.margin_m - 1e-9:
                break
            xy = q + inward * self.margin_m
        p[:2] = xy
        return p


def _inside(xy: np.ndarray, poly: np.ndarray) -> bool:
    x, y = xy
    inside = False
    n = len(poly)
    for i in range(n):
        (x1, y1), (x2, y2) = poly[i], poly[(i + 1) % n]
        if (y1 > y) != (y2 > y) and x < (x2 - x1) * (y - y1) / (y2 - y1) + x1:
            inside = not inside
    return inside


def _edge_distance(xy: np.ndarray, poly: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    """Distance to the nearest edge, the nearest point, and that edge's inward unit normal."""
    a, b = poly, np.roll(poly, -1, axis=0)
    ab = b - a
    t = np.clip(np.einsum("ij,ij->i", xy - a, ab) / np.maximum(np.einsum("ij,ij->i", ab, ab),
                                                                1e-12), 0.0, 1.0)
    q = a + t[:, None] * ab
    d = np.linalg.norm(xy - q, axis=1)
    i = int(np.argmin(d))
    area2 = float(np.sum(a[:, 0] * b[:, 1] - b[:, 0] * a[:, 1]))  # > 0: counter-clockwise
    e = ab[i] / max(np.linalg.norm(ab[i]), 1e-12)
    inward = np.array([-e[1], e[0]]) if area2 > 0 else np.array([e[1], -e[0]])
    return float(d[i]), q[i], inward


@dataclass(frozen=True)
class FollowConfig:
    heading_deg: float = 180.0   # canvas placement, as in mission.config.PlanConfig
    base_alt_m: float = 5.0
    rate_hz: float = 20.0
    max_speed_m_s: float = 2.0
    source_timeout_s: float = 0.5
    pre_stream_s: float = 1.0


@dataclass(frozen=True)
class FollowReport:
    """Why following ended, how many setpoints went out, and how many were clamped/limited."""

    reason: str
    setpoints_sent: int
    fence_clamped: int
    speed_limited: int
    held: dict[str, bool]


@dataclass
class _Counts:
    sent: int = 0
    clamped: int = 0
    limited: int = 0


class _PointFeed:
    """The source's latest point, when one last came (`clock`), and whether it ended."""

    def __init__(self, clock: Callable[[], float]) -> None:
        self.latest: CanvasPoint | None = None
        self.last_point_s = clock()
        self.ended = asyncio.Event()
        self._clock = clock

    async def read(self, source: AsyncIterator[CanvasPoint | None]) -> None:
        async for pt in source:
            if pt is None:
                break
            self.latest = pt
            self.last_point_s = self._clock()
        self.ended.set()

    def stopped(self, now: float, timeout_s: float) -> str:
        """"" while the source goes on, else why it stopped."""
        if self.ended.is_set():
            return "source ended"
        if now - self.last_point_s > timeout_s:
            return f"source silent for {now - self.last_point_s:.2f} s"
        return ""


class LiveFollower:
    """Flies `links` after a source of canvas points, each with its ENU formation offset."""

    def __init__(
        self,
        links: Sequence[VehicleLink],
        offsets_enu_m: np.ndarray,
        config: FollowConfig = FollowConfig(),
        fence: FenceENU | None = None,
        clock: Callable[[], float] = time.time,
    ) -> None:
        offsets = np.asarray(offsets_enu_m, dtype=float).reshape(-1, 3)
        if len(offsets) != len(links):
            raise UsageError(f"{len(links)} vehicles but {len(offsets)} formation offsets")
        self.links = list(links)
        self.offsets = offsets
        self.config = config
        self.fence = fence
        self._clock = clock
        self._latest: list[PositionSample | None] = [None] * len(links)
        self.setpoints: list[list[tuple[float, np.ndarray]]] = [[] for _ in links]

    def target_enu(self, point: CanvasPoint) -> np.ndarray:
        """(n, 3) desired ENU positions, before clamping and rate limiting."""
        c = np.asarray(point.pos_canvas_m, dtype=float).reshape(1, 3)
        base = canvas_to_enu(c, self.config.heading_deg, self.config.base_alt_m)[0]
        return base[None, :] + self.offsets

    async def _watch(self, i: int) -> None:
        async for p in self.links[i].positions():
            self._latest[i] = p

    async def run(self, source: AsyncIterator[CanvasPoint | None]) -> FollowReport:
        feed = _PointFeed(self._clock)
        watchers = [asyncio.create_task(self._watch(i)) for i in range(len(self.links))]
        reader = asyncio.create_task(feed.read(source))
        counts = _Counts()
        try:
            async with asyncio.timeout(10.0):
                while any(p is None or p.pos_enu_m is None for p in self._latest):
                    await asyncio.sleep(0.05)
            prev = np.array([p.pos_enu_m for p in self._latest], dtype=float)
            await self._pre_stream(prev)
            await asyncio.gather(*(link.start_offboard() for link in self.links))
            reason = await self._follow(feed, prev, counts)
        except TimeoutError:
            reason = "no vehicle position within 10 s"
        except LinkError as exc:
            reason = f"link trouble: {exc}"
        finally:
            reader.cancel()
            for w in watchers:
                w.cancel()
            for t in (reader, *watchers):
                with contextlib.suppress(asyncio.CancelledError):
                    await t
        held = await self._hold_all()
        return FollowReport(reason, counts.sent, counts.clamped, counts.limited, held)

    async def _pre_stream(self, prev: np.ndarray) -> None:
        """Stream the vehicles' own positions for `pre_stream_s` (PX4 needs setpoints before it
        accepts offboard)."""
        zero = (0.0, 0.0, 0.0)
        t_end = self._clock() + self.config.pre_stream_s
        while self._clock() < t_end:
            for link, sp in zip(self.links, prev, strict=True):
                await link.set_position_setpoint(tuple(sp), zero)
            await asyncio.sleep(1.0 / self.config.rate_hz)

    async def _follow(self, feed: _PointFeed, prev: np.ndarray, counts: _Counts) -> str:
        """Follow the feed's latest point until it ends or falls silent; returns why."""
        while True:
            now = self._clock()
            reason = feed.stopped(now, self.config.source_timeout_s)
            if reason:
                return reason
            if feed.latest is not None:
                await self._send(self.target_enu(feed.latest), prev, now, counts)
            await asyncio.sleep(1.0 / self.config.rate_hz)

    async def _send(self, desired: np.ndarray, prev: np.ndarray, now: float,
                    counts: _Counts) -> None:
        """One setpoint per vehicle toward `desired`: clamped into the fence, then at most
        `max_speed_m_s * dt` from the previous one (`prev`, updated in place)."""
        period = 1.0 / self.config.rate_hz
        max_step = self.config.max_speed_m_s * period
        for i, link in enumerate(self.links):
            d = desired[i]
            if self.fence is not None:
                c = self.fence.clamp(d)
                counts.clamped += int(not np.allclose(c, d))
                d = c
            step = d - prev[i]
            dist = float(np.linalg.norm(step))
            if dist > max_step:
                step *= max_step / dist
                counts.limited += 1
            prev[i] = prev[i] + step
            vel = tuple(float(v) for v in step / period)
            await link.set_position_setpoint(tuple(float(v) for v in prev[i]), vel)
            self.setpoints[i].append((now, prev[i].copy()))
            counts.sent += 1

    async def _hold_all(self) -> dict[str, bool]:
        async def hold(link: VehicleLink) -> bool:
            try:
                await link.hold()
                return True
            except LinkError:
                return False

        results = await asyncio.gather(*(hold(link) for link in self.links))
        return {link.name: ok for link, ok in zip(self.links, results, strict=True)}
