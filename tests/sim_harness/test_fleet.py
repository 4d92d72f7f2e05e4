"""Fleet: grid homes, ports and system ids, flight logs, and configuration errors."""

from __future__ import annotations

import asyncio
import itertools
import math
from pathlib import Path

import pymap3d
import pytest

from sim_harness.errors import SimConfigError
from sim_harness.fleet import DEFAULT_ORIGIN, Fleet, grid_homes
from sim_harness.flight_log import COLUMNS, read_flight_log
from sim_harness.ports import free_udp_ports
from tests.sim_harness.endpoint_helpers import MavutilGcs

pytestmark = pytest.mark.timeout(60)


def test_grid_homes_are_spacing_apart_east_then_north() -> None:
    homes = grid_homes(5, DEFAULT_ORIGIN, 4.0)  # 3 columns: 0 1 2 / 3 4
    assert homes[0] == pytest.approx(DEFAULT_ORIGIN)
    for i, (col, row) in enumerate([(0, 0), (1, 0), (2, 0), (0, 1), (1, 1)]):
        e, n, u = pymap3d.geodetic2enu(*homes[i], *DEFAULT_ORIGIN)
        assert (e, n, u) == pytest.approx((4.0 * col, 4.0 * row, 0.0), abs=1e-6)


@pytest.mark.parametrize(
    ("kwargs", "needle"),
    [
        ({"n_vehicles": 0}, "at least one"),
        ({"n_vehicles": 2, "ports": [1]}, "2 vehicles"),
        ({"n_vehicles": 1, "speedup": 0}, "speedup"),
        ({"n_vehicles": 1, "spacing_m": -1}, "spacing"),
        ({"n_vehicles": 2, "faults": "3:loss=5"}, "fleet has system ids \\[1, 2\\]"),
        ({"n_vehicles": 1, "faults": "1:nonsense=1"}, "unknown fault"),
        ({"n_vehicles": 1, "dt_s": 0.5}, "dt_s"),
    ],
)
def test_bad_fleet_configuration_is_a_typed_error(kwargs: dict, needle: str) -> None:
    n = kwargs.pop("n_vehicles")
    with pytest.raises(SimConfigError, match=needle):
        Fleet(n, **kwargs)


def test_each_vehicle_sends_to_its_port_and_all_to_the_gcs_port(tmp_path: Path) -> None:
    *ports, gcs_port = free_udp_ports(4)
    clients = [MavutilGcs(p) for p in ports]
    gcs = MavutilGcs(gcs_port)

    async def body() -> None:
        async with Fleet(3, ports=ports, gcs_port=gcs_port, speedup=4.0, log_dir=tmp_path,
                         spacing_m=3.0) as fleet:
            for i, c in enumerate(clients):
                hb = await asyncio.to_thread(c.wait_heartbeat)
                assert hb.get_srcSystem() == i + 1
            seen: set[int] = set()
            for _ in range(30):
                hb = await asyncio.to_thread(gcs.recv, "HEARTBEAT", 3.0)
                seen.add(hb.get_srcSystem())
                if seen == {1, 2, 3}:
                    break
            assert seen == {1, 2, 3}
            await fleet.run_until(lambda: fleet.t_s > 2.0, 20.0)
        assert fleet.t_s > 2.0

    try:
        asyncio.run(body())
    finally:
        for c in [*clients, gcs]:
            c.close()
    for sysid in (1, 2, 3):
        rows = read_flight_log(tmp_path / f"vehicle_{sysid}.csv")
        assert tuple(rows[0].keys()) == COLUMNS
        ts = [float(r["t_s"]) for r in rows]
        assert ts == sorted(ts) and ts[-1] >= 1.9
        # Every 0.05 s of vehicle time, plus the final state at shutdown.
        gaps = [b - a for a, b in itertools.pairwise(ts)]
        assert all(math.isclose(g, 0.05, abs_tol=0.005) for g in gaps[:-1])
        assert 0 < gaps[-1] <= 0.05 + 1e-6
        assert {r["armed"] for r in rows} == {"0"}
        # ENU of the log is from the vehicle's own home: on the ground at the origin.
        assert abs(float(rows[-1]["east_m"])) < 0.05 and abs(float(rows[-1]["up_m"])) < 0.05
    lon1 = float(read_flight_log(tmp_path / "vehicle_1.csv")[0]["lon_deg"])
    lon2 = float(read_flight_log(tmp_path / "vehicle_2.csv")[0]["lon_deg"])
    e, _, _ = pymap3d.geodetic2enu(DEFAULT_ORIGIN[0], lon2, DEFAULT_ORIGIN[2],
                                   DEFAULT_ORIGIN[0], lon1, DEFAULT_ORIGIN[2])
    assert e == pytest.approx(3.0, abs=0.01)


def test_as_fast_as_possible_runs_ahead_of_wall_time() -> None:
    async def body() -> float:
        loop = asyncio.get_running_loop()
        async with Fleet(2, ports="free", speedup=math.inf) as fleet:
            assert len(set(fleet.ports)) == 2
            assert fleet.client_url(1) == f"udpin://127.0.0.1:{fleet.ports[1]}"
            w0 = loop.time()
            assert await fleet.run_until(lambda: fleet.t_s >= 20.0, 30.0)
            return fleet.t_s / (loop.time() - w0)

    # Vehicle time outruns wall time (a property, not a timing bound: any factor > 1).
    assert asyncio.run(body()) > 1.0


def test_client_may_talk_first_to_a_fixed_vehicle_port() -> None:
    """Like PX4 SITL's 14580+i: the vehicle learns a peer from its first datagram."""
    from pymavlink import mavutil

    target, vport = free_udp_ports(2)

    async def body() -> None:
        async with Fleet(1, ports=[target], vehicle_ports=[vport], speedup=2.0):
            conn = mavutil.mavlink_connection(f"udpout:127.0.0.1:{vport}", source_system=250)
            try:
                conn.mav.heartbeat_send(6, 8, 0, 0, 0)
                hb = await asyncio.to_thread(conn.recv_match, type="HEARTBEAT", blocking=True,
                                             timeout=5.0)
                assert hb is not None and hb.get_srcSystem() == 1
            finally:
                conn.close()

    asyncio.run(body())


def test_system_time_comes_from_the_injected_unix_clock() -> None:
    (port,) = free_udp_ports(1)
    g = MavutilGcs(port)

    async def body() -> None:
        async with Fleet(1, ports=[port], speedup=3.0, unix_time_s=lambda: 1_800_000_000.0):
            await asyncio.to_thread(g.wait_heartbeat)
            st = await asyncio.to_thread(g.recv, "SYSTEM_TIME", 5.0,
                                         lambda m: m.time_boot_ms > 1000)
            # GPS-like time = injected unix time at start + vehicle time since start.
            assert st.time_unix_usec - 1000 * st.time_boot_ms == pytest.approx(1.8e15, abs=2e3)

    try:
        asyncio.run(body())
    finally:
        g.close()


def test_a_vehicle_port_in_use_is_a_typed_error_and_nothing_stays_open() -> None:
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as busy:
        busy.bind(("127.0.0.1", 0))
        taken = busy.getsockname()[1]
        (free,) = free_udp_ports(1)
        fleet = Fleet(2, ports=free_udp_ports(2), vehicle_ports=[free, taken])

        async def body() -> None:
            with pytest.raises(SimConfigError, match="vehicle 2: cannot open UDP socket"):
                await fleet.start()

        asyncio.run(body())
        assert all(v.transport is None for v in fleet.vehicles)
