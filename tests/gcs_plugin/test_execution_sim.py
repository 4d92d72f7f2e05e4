"""Offboard execution against a simulated vehicle: pre-stream, pos+vel+acc schedule, corridor
breach → hold; mission-mode params are covered in test_px4_link_sim."""

from __future__ import annotations

import asyncio
import dataclasses

import numpy as np
import pytest

from gcs_plugin.swarm.execution import Corridor, OffboardAbortedError, OffboardStreamer, Schedule
from gcs_plugin.swarm.flight_record import FlightRecorder, deviation_stats
from mission.model import Trajectory
from mission.setpoints import offboard_setpoints
from tests.gcs_plugin.sim_helpers import async_test, sim_links

pytestmark = pytest.mark.timeout(120)

SQUARE = np.array([[0, 0, 4], [1.5, 0, 4], [1.5, 0, 5.5], [0, 0, 5.5], [0, 0, 4]], float)


def _schedule(path: np.ndarray, speed: float = 1.0, rate_hz: float = 20.0) -> Schedule:
    seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
    t = np.concatenate([[0], np.cumsum(seg / speed)])
    traj = Trajectory(t_s=t, pos_enu_m=path, light_on=np.ones(len(t), bool))
    return Schedule.of(offboard_setpoints(traj, rate_hz=rate_hz, max_acc_m_s2=2.0))


async def _airborne(link, alt_m: float = 4.0) -> None:
    await link.arm()
    await link.takeoff(alt_m)
    async with asyncio.timeout(30):
        async for p in link.positions():
            if p.alt_rel_home_m > alt_m - 0.3:
                return


@async_test
async def test_offboard_stream_flies_vertical_square_then_holds():
    # Real time: the streamer runs on the wall clock, so vehicle time must too (a faster sim
    # would see the feed-forward velocities scaled wrong).
    async with sim_links(1, speedup=1.0) as (fleet, (link,)):
        await _airborne(link)
        rec = FlightRecorder(link)
        rec_task = asyncio.create_task(rec.run())
        sched = _schedule(SQUARE, speed=1.0)
        streamer = OffboardStreamer(link, rate_hz=20.0, pre_stream_s=0.5, link_timeout_s=3.0,
                                    corridor=Corridor(SQUARE, 1.0))
        rep = await streamer.fly(sched)
        rec_task.cancel()
        assert rep.sent >= len(sched.t_s) * 0.9
        assert rep.max_late_s < 0.25
        flown = rec.enu_between(rep.started_unix_s, rep.finished_unix_s)
        dev = deviation_stats(flown, SQUARE)
        assert dev.n_samples > 20
        assert dev.mean_m < 0.25 and dev.max_m < 0.8, dev
        assert await fleet.run_until(lambda: fleet.vehicles[0].autopilot.mode.name ==
                                     "AUTO_LOITER", 5.0)


@async_test
async def test_offboard_corridor_breach_holds_and_reports():
    async with sim_links(1, speedup=1.0) as (fleet, (link,)):
        await _airborne(link)
        # The schedule leaves the planned path sideways: 4 m north of a 1 m corridor.
        planned = np.array([[0, 0, 4], [3, 0, 4]], float)
        sched = _schedule(np.array([[0, 0, 4], [0, 4, 4], [3, 4, 4]], float), speed=2.0)
        streamer = OffboardStreamer(link, rate_hz=20.0, pre_stream_s=0.5, link_timeout_s=3.0,
                                    corridor=Corridor(planned, 1.0))
        with pytest.raises(OffboardAbortedError, match=r"px4:1.*left its corridor by .* hold"):
            await streamer.fly(sched)
        ap = fleet.vehicles[0].autopilot
        assert await fleet.run_until(lambda: ap.mode.name == "AUTO_LOITER", 5.0)
        north = ap.pos_ned_m[0]
        assert 1.0 < north < 3.5, ap.pos_ned_m


@pytest.mark.slow
@async_test
async def test_offboard_link_cut_aborts_stream_and_vehicle_fails_safe():
    async with sim_links(1, speedup=1.0) as (fleet, (link,)):
        await _airborne(link)
        sched = _schedule(SQUARE, speed=0.5)
        streamer = OffboardStreamer(link, rate_hz=20.0, pre_stream_s=0.5, link_timeout_s=1.0)
        t = fleet.t_s
        filt = fleet.vehicles[0].transport._filter  # outage from 2 s into the stream, 20 s long
        filt.faults = dataclasses.replace(filt.faults, outages_s=((t + 2.5, t + 22.5),))
        with pytest.raises(OffboardAbortedError, match=r"no telemetry for .* hold"):
            await streamer.fly(sched)
        ap = fleet.vehicles[0].autopilot
        # The hold could not reach it; PX4's own offboard-loss failsafe takes over.
        assert await fleet.run_until(lambda: ap.mode.name != "OFFBOARD", 10.0), ap.mode
