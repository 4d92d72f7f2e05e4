"""CrazyflieLink (real cflib) against simulated Crazyflies over UDP on free ports."""

import asyncio
import socket
import time

import numpy as np
import pytest

from gcs_plugin.errors import CommandDenied, LinkError, LinkTimeout
from gcs_plugin.links.base import VehicleLink
from gcs_plugin.links.crazyflie import CrazyflieBroadcaster, CrazyflieLink
from mission.crazyflie_trajectory import plan_crazyflie_trajectory
from mission.model import GeoPoint
from sim_harness.crazyflie.server import CrazyflieSimServer
from sim_harness.ports import free_udp_ports
from tests.geometry_oracle import distance_to_polyline
from tests.mission.test_crazyflie_trajectory import polyline_trajectory


def square(x0, pen):
    c = [[x0, 0, 1.0], [x0 + 0.6, 0, 1.0], [x0 + 0.6, 0, 1.6], [x0, 0, 1.6], [x0, 0, 1.0]]
    return polyline_trajectory(c, 0.6, light=pen)


def test_synchronized_flight_follows_stroke_with_led_ring():
    ports = free_udp_ports(3)
    srv = CrazyflieSimServer(ports[:2], broadcast_port=ports[2],
                             start_positions_m=[(0, 0, 0), (1, 0, 0)])  # fmt: skip
    pen = [True, False, True, True]  # pen up on the right side
    trajs = [square(0.0, pen), square(1.0, pen)]

    async def fly():
        links = [CrazyflieLink(u) for u in srv.uris]
        await asyncio.gather(*(link.connect(10) for link in links))
        try:
            await asyncio.gather(*(link.wait_ready(10) for link in links))
            batt = links[0].battery_hub.latest
            assert 4.0 < batt.voltage_v <= 4.2 and batt.remaining_frac > 0.9
            await asyncio.gather(*(link.takeoff(1.0) for link in links))
            plans = [plan_crazyflie_trajectory(t) for t in trajs]
            for link, plan in zip(links, plans, strict=True):
                await link.upload_trajectory(plan)
            bc = CrazyflieBroadcaster(srv.broadcast_uri)
            bc.open()
            t0 = time.time() + 0.2
            await asyncio.sleep(t0 - time.time())
            bc.start_trajectory(1)  # one packet starts both
            for link in links:
                link.mark_started(t0)
            await bc.aclose()
            await asyncio.gather(*(link.wait_finished(20) for link in links))
            lq = links[0].link_quality_hub.latest
            assert lq is not None and lq.latency_ms is not None and lq.latency_ms < 100
            await asyncio.gather(*(link.land() for link in links))
            assert await asyncio.to_thread(
                srv.wait_until, lambda: not any(v.motors_on for v in srv.vehicles), 10
            )
        finally:
            await asyncio.gather(*(link.close() for link in links))

    with srv:
        asyncio.run(fly())
    assert srv.error is None
    starts = []
    for v, traj in zip(srv.vehicles, trajs, strict=True):
        (start,) = [e.t_s for e in v.events if e.kind == "start_trajectory"]
        starts.append(start)
        tr = np.array(v.track)
        sel = (tr[:, 0] >= start) & (tr[:, 0] <= start + traj.duration_s)
        flown = tr[sel]
        ref = np.column_stack([np.interp(flown[:, 0] - start, traj.t_s, traj.pos_enu_m[:, k])
                               for k in range(3)])  # fmt: skip
        timed_err = np.linalg.norm(flown[:, 1:] - ref, axis=1)
        assert timed_err.mean() < 0.02 and timed_err.max() < 0.06
        assert distance_to_polyline(flown[:, 1:], traj.pos_enu_m).max() < 0.04
        # LED ring: on, off at pen-up, on again, off at the end; each within 0.2 s of the plan
        changes = [(t - start, c is not None) for t, c in v.ring_history if t >= start - 0.5]
        assert [on for _, on in changes] == [True, False, True, False]
        expected = [0.0, 1.0, 2.0, 4.0]  # 0.6 m sides at 0.6 m/s
        assert np.allclose([t for t, _ in changes], expected, atol=0.2)
    assert abs(starts[0] - starts[1]) <= 0.011  # the same broadcast packet, same physics step


def test_link_refusals_and_connect_timeout():
    (port,) = free_udp_ports(1)

    async def run():
        link = CrazyflieLink(f"udp://127.0.0.1:{port}", name="cf:dead")
        assert isinstance(link, VehicleLink)
        # nothing on the port: the kernel's "port unreachable" reaches cflib's udp driver at once
        with pytest.raises(LinkError, match=r"cf:dead.*connect.*Connection refused"):
            await link.connect(timeout_s=1.0)
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as mute:  # there, never answers
            mute.bind(("127.0.0.1", port))
            with pytest.raises(LinkTimeout, match="cf:dead"):
                await CrazyflieLink(f"udp://127.0.0.1:{port}", name="cf:dead").connect(1.0)
        with CrazyflieSimServer([port]) as srv:
            link = CrazyflieLink(srv.uris[0])
            await link.connect(10)
            try:
                with pytest.raises(CommandDenied, match="trajectories"):
                    await link.upload_mission([])
                with pytest.raises(CommandDenied):
                    await link.goto(GeoPoint(47.0, 8.0, 500.0))
                with pytest.raises(CommandDenied, match="no trajectory"):
                    await link.start_mission()
                await link.wait_ready(5)
                await link.takeoff(0.5)
                await link.emergency_stop()
                assert await asyncio.to_thread(srv.wait_until, lambda: srv.vehicles[0].locked, 5)
                assert await asyncio.to_thread(
                    srv.wait_until, lambda: srv.vehicles[0].pos_m[2] == 0.0, 5
                )
            finally:
                await link.close()

    asyncio.run(run())


def test_long_trajectory_flies_in_chunks_uploaded_during_flight():
    """Five chunks of 3 pieces: chunks 2..4 are written into the memory half just flown."""
    (port,) = free_udp_ports(1)
    theta = np.linspace(0, 2 * np.pi, 120)
    p = np.column_stack([0.4 * np.cos(theta) - 0.4, np.zeros(120), 1.0 + 0.4 * np.sin(theta)])
    from mission.model import Trajectory
    from mission.timing import time_path

    traj = Trajectory(t_s=time_path(p, 0.6, 2.0), pos_enu_m=p, light_on=np.ones(120, bool))
    plan = plan_crazyflie_trajectory(traj, max_pieces_per_chunk=3, initial_piece_s=0.4)
    assert len(plan.chunks) >= 5

    async def run(srv):
        link = CrazyflieLink(srv.uris[0])
        await link.connect(10)
        try:
            await link.wait_ready(5)
            await link.takeoff(1.0)
            progress = []

            async def watch():
                async for m in link.mission_progress():
                    progress.append(m.current)

            w = asyncio.create_task(watch())
            await link.upload_trajectory(plan)
            await link.start_mission(time.time() + 0.1)
            await link.wait_finished(plan.duration_s + 10)
            await asyncio.sleep(0.05)
            w.cancel()
            assert progress[-1] == plan.n_pieces and len(progress) == len(plan.chunks) + 1
            await link.land()
        finally:
            await link.close()

    with CrazyflieSimServer([port]) as srv:
        asyncio.run(run(srv))
        v = srv.vehicles[0]
    starts = [e for e in v.events if e.kind == "start_trajectory"]
    assert [e.detail["id"] for e in starts] == [1 + k % 2 for k in range(len(plan.chunks))]
    t_start = starts[0].t_s
    tr = np.array(v.track)
    sel = (tr[:, 0] >= t_start) & (tr[:, 0] <= t_start + plan.duration_s)
    ref = plan.position_m(tr[sel, 0] - t_start + plan.t0_s)
    err = np.linalg.norm(tr[sel, 1:] - ref, axis=1)
    assert err.max() < 0.05  # no jump where one chunk hands over to the next


def test_swarm_controller_flies_crazyflies_like_px4():
    """The same SwarmController fan-out, agreed-instant start and monitor as for PX4."""
    from gcs_plugin.swarm.fleet import FlightState, SwarmController

    ports = free_udp_ports(2)
    trajs = [square(0.0, [True] * 4), square(1.0, [True] * 4)]
    plans = {f"cf{i + 1}": plan_crazyflie_trajectory(t) for i, t in enumerate(trajs)}

    async def run(srv):
        links = [CrazyflieLink(u, name=f"cf{i + 1}") for i, u in enumerate(srv.uris)]
        swarm = SwarmController(links)
        try:
            assert all(r.ok for r in (await swarm.connect_all(10)).values())
            assert all(r.ok for r in (await swarm.wait_ready_all(10)).values())
            assert all(r.ok for r in (await swarm.each(lambda k: k.takeoff(1.0))).values())
            up = await swarm.each(lambda k: k.upload_trajectory(plans[k.name]))
            assert all(r.ok for r in up.values())
            refused = await swarm.upload_all({"cf1": []})
            assert not refused["cf1"].ok and refused["cf1"].error_type == "CommandDenied"
            report = await swarm.start_all(lead_s=0.3)
            assert report.ack_spread_s < 0.05
            tracks = await swarm.monitor(timeout_s=20)
            assert {n: t.state for n, t in tracks.items()} == {
                "cf1": FlightState.FINISHED, "cf2": FlightState.FINISHED}  # fmt: skip
            assert all(r.ok for r in (await swarm.land_all()).values())
            assert await asyncio.to_thread(
                srv.wait_until, lambda: not any(v.motors_on for v in srv.vehicles), 10
            )
        finally:
            await swarm.close_all()

    with CrazyflieSimServer(ports, start_positions_m=[(0, 0, 0), (1, 0, 0)]) as srv:
        asyncio.run(run(srv))
