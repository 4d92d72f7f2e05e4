"""Motion capture → external pose → Crazyflies; a lost rigid body lands its drone."""

import asyncio

import numpy as np
import pytest

from gcs_plugin.errors import LinkError, LinkTimeout, UsageError
from gcs_plugin.links.crazyflie import CrazyflieLink
from gcs_plugin.links.mocap import MocapBridge, MocapReader, parse_mocap_spec
from sim_harness.crazyflie.server import CrazyflieSimServer
from sim_harness.mocap_feed import SimMocapFeed
from sim_harness.ports import free_udp_ports


async def until(condition, timeout_s: float) -> None:
    """Wait for `condition()` to become true, failing after `timeout_s`."""
    async with asyncio.timeout(timeout_s):
        while not condition():
            await asyncio.sleep(0.01)


def extpose_rate_hz(v, t_from, t_to):
    n = sum(1 for t in v.extpose_times_s if t_from <= t <= t_to)
    return n / (t_to - t_from)


async def flying_pair(srv):
    links = [CrazyflieLink(u, name=f"cf{i + 1}") for i, u in enumerate(srv.uris)]
    await asyncio.gather(*(link.connect(10) for link in links))
    await asyncio.gather(*(link.wait_ready(10) for link in links))
    await asyncio.gather(*(link.takeoff(0.5) for link in links))
    return links


def test_parse_mocap_spec():
    assert parse_mocap_spec("vicon:10.0.0.5") == ("vicon", {"hostname": "10.0.0.5"})
    assert parse_mocap_spec("mock") == ("mock", {})
    assert parse_mocap_spec("mock:cf1(0,0,0,1,0,0,0)") == (
        "mock", {"rigid_bodies": "cf1(0,0,0,1,0,0,0)"})  # fmt: skip
    with pytest.raises(UsageError, match="HOST"):
        parse_mocap_spec("vicon")
    with pytest.raises(UsageError, match="backend"):
        parse_mocap_spec("kinect:1.2.3.4")


def test_mock_backend_feeds_extpose_and_missing_body_lands():
    srv = CrazyflieSimServer(free_udp_ports(2), start_positions_m=[(0, 0, 0), (1, 0, 0)])

    async def run():
        links = await flying_pair(srv)
        reader = MocapReader("mock", {"rigid_bodies": "cf1(0.1,0.2,0.3,1,0,0,0)"})
        await reader.start(timeout_s=5)
        bridge = MocapBridge(reader, {"cf1": links[0], "cf2": links[1]}, stale_after_s=0.3)
        bridge.start()
        try:
            t_a = srv.vehicles[0].t_s
            assert await asyncio.to_thread(srv.wait_until, lambda: not srv.vehicles[1].motors_on, 8)
            t_b = srv.vehicles[0].t_s
            assert extpose_rate_hz(srv.vehicles[0], t_a + 0.5, t_b) >= 50
            assert srv.vehicles[0].last_extpose == pytest.approx((0.1, 0.2, 0.3, 0, 0, 0, 1))
            assert srv.vehicles[0].flying  # its body is there: it keeps flying
            assert [(e.body, e.kind) for e in bridge.events] == [("cf2", "lost")]
            assert any(e.kind == "land" for e in srv.vehicles[1].events)
        finally:
            await bridge.stop()
            reader.stop()
            await links[0].land()
            await asyncio.gather(*(link.close() for link in links))

    with srv:
        asyncio.run(run())


def test_sim_feed_occluded_body_lands_only_that_drone():
    srv = CrazyflieSimServer(free_udp_ports(2), start_positions_m=[(0, 0, 0), (1, 0, 0)])
    feed = SimMocapFeed(srv, noise_std_m=0.001, rng=np.random.default_rng(3))

    async def run():
        links = await flying_pair(srv)
        reader = MocapReader("sim", connect=feed.connect)
        await reader.start(timeout_s=5)
        bridge = MocapBridge(reader, {"cf1": links[0], "cf2": links[1]}, stale_after_s=0.2)
        bridge.start()
        try:
            t_a = srv.vehicles[1].t_s
            await asyncio.sleep(1.0)
            assert not bridge.events
            feed.occlude("cf2")
            assert await asyncio.to_thread(srv.wait_until, lambda: not srv.vehicles[1].motors_on, 8)
            v1, v2 = srv.vehicles
            assert extpose_rate_hz(v2, t_a + 0.2, t_a + 1.0) >= 50
            assert v1.flying and np.allclose(v1.last_extpose[:3], v1.pos_m, atol=0.01)
            assert [(e.body, e.kind) for e in bridge.events] == [("cf2", "lost")]
            feed.reveal("cf2")
            await until(lambda: len(bridge.events) >= 2, timeout_s=5.0)
            assert [e.kind for e in bridge.events] == ["lost", "recovered"]
        finally:
            await bridge.stop()
            reader.stop()
            feed.stop()
            await links[0].land()
            await asyncio.gather(*(link.close() for link in links))

    with srv:
        asyncio.run(run())


def test_reader_connect_timeout_and_failure():
    import threading

    release = threading.Event()

    def hangs(kind, options):
        release.wait(10)  # like motioncapture.connect with no server answering
        raise OSError("no server")

    def fails(kind, options):
        raise OSError("Connect failed.")

    async def run():
        with pytest.raises(LinkTimeout, match="mocap"):
            await MocapReader("vicon", {"hostname": "x"}, connect=hangs).start(timeout_s=0.3)
        release.set()
        with pytest.raises(LinkError, match="Connect failed"):
            await MocapReader("vicon", {"hostname": "x"}, connect=fails).start(timeout_s=2)

    asyncio.run(run())
