"""Live following against two simulated vehicles: tracks a moving pen in formation, holds when
the source goes silent. Real time (the follower streams on the wall clock)."""

from __future__ import annotations

import asyncio
import math
import time

import numpy as np
import pytest

from gcs_plugin.operator.following import CanvasPoint, FenceENU, FollowConfig, LiveFollower
from tests.gcs_plugin.sim_helpers import async_test, sim_links

pytestmark = pytest.mark.timeout(120)


async def _airborne(links, alt_m: float = 4.0) -> None:
    async def one(link):
        await link.arm()
        await link.takeoff(alt_m)
        async for p in link.positions():
            if p.alt_rel_home_m > alt_m - 0.3:
                return

    async with asyncio.timeout(30):
        await asyncio.gather(*(one(link) for link in links))


async def pen(duration_s: float, stop: asyncio.Event):
    """A pen on a circle of radius 1 m around canvas (0, 1) at 0.6 m/s, then silent."""
    t0 = time.time()
    while (t := time.time() - t0) < duration_s:
        a = 0.6 * t  # rad/s at 1 m radius = 0.6 m/s
        yield CanvasPoint(time.time(), (math.sin(a), 1.0 - math.cos(a), 0.0))
        await asyncio.sleep(0.05)
    await stop.wait()  # the hand is lost: no more points, the generator stays alive
    yield None


@async_test
async def test_following_tracks_moving_pen_in_formation_and_holds_when_source_stops():
    async with sim_links(2, speedup=1.0, spacing_m=5.0) as (fleet, links):
        origin = await links[0].home()
        for link in links:
            link.enu_origin = origin  # one ENU frame for the formation
        await _airborne(links)
        offsets = np.array([[0.0, 0.0, 0.0], [5.0, 0.0, 0.0]])
        fence = FenceENU(((-3, -3), (8, -3), (8, 3), (-3, 3)), 1.0, 8.0, margin_m=0.5)
        cfg = FollowConfig(heading_deg=180.0, base_alt_m=4.0, rate_hz=20.0,
                           max_speed_m_s=2.0, source_timeout_s=0.5, pre_stream_s=0.5)
        follower = LiveFollower(links, offsets, cfg, fence)
        positions: list[list] = [[], []]

        async def watch(i):
            async for p in links[i].positions():
                positions[i].append((p.t_s, np.array(p.pos_enu_m)))

        watchers = [asyncio.create_task(watch(i)) for i in range(2)]
        stop = asyncio.Event()
        report = await follower.run(pen(6.0, stop))
        for w in watchers:
            w.cancel()
        assert report.reason.startswith("source silent"), report
        assert report.held == {"px4:1": True, "px4:2": True}
        assert report.setpoints_sent > 150
        assert report.fence_clamped == 0
        for i in range(2):
            sp = np.array([p for _, p in follower.setpoints[i]])
            # where each vehicle was vs where it was told to be (after 1.5 s of settling)
            t_sp = np.array([t for t, _ in follower.setpoints[i]])
            pos = [(t, p) for t, p in positions[i] if t_sp[0] + 1.5 < t < t_sp[-1]]
            err = [np.linalg.norm(p - sp[np.searchsorted(t_sp, t) - 1]) for t, p in pos]
            assert len(err) > 20
            assert np.mean(err) < 0.35, (i, np.mean(err), np.max(err))
            # the formation offset is kept: vehicle 2 flies 5 m east of vehicle 1's setpoint
        d = np.array([p for _, p in follower.setpoints[1]]) - \
            np.array([p for _, p in follower.setpoints[0]])
        np.testing.assert_allclose(d[-1], [5.0, 0.0, 0.0], atol=1e-6)
        assert await fleet.run_until(
            lambda: all(v.autopilot.mode.name == "AUTO_LOITER" for v in fleet.vehicles), 5.0)


@async_test
async def test_following_clamps_to_fence_and_speed_limit():
    async with sim_links(1, speedup=1.0) as (_fleet, links):
        await _airborne(links)
        fence = FenceENU(((-2, -2), (2, -2), (2, 2), (-2, 2)), 1.0, 6.0, margin_m=0.5)
        cfg = FollowConfig(heading_deg=180.0, base_alt_m=4.0, max_speed_m_s=1.0,
                           source_timeout_s=0.3, pre_stream_s=0.3)
        follower = LiveFollower(links, np.zeros((1, 3)), cfg, fence)

        async def far_pen():
            for _ in range(30):  # a pen 10 m away: outside the fence, a jump far over 1 m/s
                yield CanvasPoint(time.time(), (10.0, 5.0, 0.0))
                await asyncio.sleep(0.05)

        report = await follower.run(far_pen())
        assert report.reason == "source ended"
        assert report.fence_clamped > 0 and report.speed_limited > 0
        sp = np.array([p for _, p in follower.setpoints[0]])
        steps = np.linalg.norm(np.diff(sp, axis=0), axis=1)
        assert steps.max() <= 1.0 / cfg.rate_hz + 1e-9
        assert np.all(np.abs(sp[:, :2]) <= 1.5 + 1e-9) and np.all(sp[:, 2] <= 5.5 + 1e-9)
