"""Both dynamics backends in one fleet fly the same mission (uploaded over MAVLink, relative to
each vehicle's home) and their flight logs agree; the JSBSim vehicle hovers stably."""

from __future__ import annotations

import asyncio
import importlib.util
from pathlib import Path

import numpy as np
import pytest

from sim_harness.fleet import Fleet
from sim_harness.flight_log import read_flight_log
from sim_harness.geodesy import ned2geodetic
from sim_harness.ports import free_udp_ports
from tests.sim_harness.endpoint_helpers import Item, M, MavutilGcs

pytestmark = [
    pytest.mark.timeout(120),
    pytest.mark.skipif(importlib.util.find_spec("sim_harness.dynamics.jsbsim_backend") is None,
                       reason="JSBSim backend not in this checkout"),
]

# (north, east) offsets of the waypoints from each vehicle's home, metres; altitude 8 m.
LEGS_M = [(0.0, 0.0), (10.0, 0.0), (10.0, 10.0), (0.0, 10.0)]
ALT_M = 8.0
PATHS_AGREE_M = 0.5  # largest distance of a point of one logged path from the other path


def _mission(home: tuple[float, float, float]) -> list[Item]:
    items = [Item(M.MAV_FRAME_MISSION, M.MAV_CMD_DO_CHANGE_SPEED, 0, 0, 0.0, 1.0, 2.0, -1.0)]
    for n, e in LEGS_M:
        lat, lon, _ = ned2geodetic(n, e, 0.0, *home)
        items.append(Item(M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, M.MAV_CMD_NAV_WAYPOINT,
                          round(lat * 1e7), round(lon * 1e7), ALT_M, param2=0.5))
    return items


def test_pointmass_and_jsbsim_fly_the_same_mission(tmp_path: Path) -> None:
    ports = free_udp_ports(2)
    gcs = [MavutilGcs(p) for p in ports]

    async def body() -> None:
        async with Fleet(2, ports=ports, speedup=8.0, dynamics=["pointmass", "jsbsim"],
                         spacing_m=30.0, log_dir=tmp_path) as fleet:
            for g, v in zip(gcs, fleet.vehicles, strict=True):
                await asyncio.to_thread(g.wait_heartbeat)
                result, _ = await asyncio.to_thread(g.upload, _mission(v.autopilot.home))
                assert result == M.MAV_MISSION_ACCEPTED
            for g in gcs:
                assert await asyncio.to_thread(g.command, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
            for g in gcs:
                assert await asyncio.to_thread(g.command, M.MAV_CMD_MISSION_START, 0) == 0
            aps = [v.autopilot for v in fleet.vehicles]
            assert await fleet.run_until(lambda: all(a.mission_finished for a in aps), 60)
            t_end = fleet.t_s
            # Hover at the end (PX4 holds): 5 s more, the JSBSim vehicle must stay put.
            assert await fleet.run_until(lambda: fleet.t_s > t_end + 5.0, 20)

    try:
        asyncio.run(body())
    finally:
        for g in gcs:
            g.close()
    logs = [read_flight_log(tmp_path / f"vehicle_{i}.csv") for i in (1, 2)]
    enu = [np.array([[float(r["east_m"]), float(r["north_m"]), float(r["up_m"])]
                     for r in log]) for log in logs]
    flying = [e[e[:, 2] > 0.5] for e in enu]
    # Same mission, same controller: the two bodies fly (nearly) the same path. The starts
    # differ by a command round trip, so compare paths in space (nearest logged point).
    d = np.linalg.norm(flying[1][:, None, :] - flying[0][None, :, :], axis=2).min(axis=1)
    assert float(d.max()) < PATHS_AGREE_M, f"paths differ by up to {d.max():.2f} m"
    last_n, last_e = LEGS_M[-1]
    hover = enu[1][-40:]  # the last 2 s of the JSBSim vehicle
    # Holds within the acceptance radius (0.5 m) of the last waypoint, steadily.
    assert np.all(np.hypot(hover[:, 0] - last_e, hover[:, 1] - last_n) < 0.5)
    assert np.allclose(hover[:, 2], ALT_M, atol=0.2)
    assert float(np.ptp(hover, axis=0).max()) < 0.1
