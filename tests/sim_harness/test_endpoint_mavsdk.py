"""Real MAVSDK (4.x, `mavsdk.asyncio`) against a simulated vehicle over UDP loopback.

One flight, in order: connect, health OK, home; parameters; upload and download a mission with
both `mission` and `mission_raw`; arm, fly the mission to its end, return and land (disarmed
afterwards); the flight log follows the mission path within TOLERANCE_M. The fleet runs in the
test's event loop: MAVSDK's asyncio wrappers run their blocking calls in executor threads.
"""

from __future__ import annotations

import asyncio
import math
from pathlib import Path

import numpy as np
import pytest
from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.mission import MissionAsync, MissionItem, MissionPlan
from mavsdk.asyncio.plugins.mission_raw import MissionItem as RawItem
from mavsdk.asyncio.plugins.mission_raw import MissionRawAsync
from mavsdk.asyncio.plugins.param import ParamAsync
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync

from sim_harness.fleet import Fleet
from sim_harness.flight_log import read_flight_log
from sim_harness.geodesy import geodetic2ned, ned2geodetic
from sim_harness.ports import free_udp_ports
from tests.geometry_oracle import distance_to_polyline
from tests.sim_harness.endpoint_helpers import first_matching

pytestmark = pytest.mark.timeout(120)

SPEEDUP = 8.0
ALT_M = 8.0
# Largest allowed distance of the logged path (in mission mode) from the planned polyline:
# the vertical climb over home to the first waypoint's altitude, then waypoint to waypoint.
TOLERANCE_M = 1.0  # measured: 0.40 m (2 m/s, fly-through, acceptance radius 0.5 m)


def _square(home: tuple[float, float, float]) -> list[tuple[float, float]]:
    """A 12 m square north-east of home, as (lat, lon)."""
    return [ned2geodetic(12 * a, 12 * b, 0.0, *home)[:2] for a, b in
            ((0.3, 0.3), (1, 0.3), (1, 1), (0.3, 1), (0.3, 0.3))]


def test_mavsdk_full_flight(tmp_path: Path) -> None:
    asyncio.run(_flight(tmp_path))


async def _flight(tmp_path: Path) -> None:
    (port,) = free_udp_ports(1)
    mavsdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    async with Fleet(1, ports=[port], speedup=SPEEDUP, log_dir=tmp_path, seed=1) as fleet:
        ap = fleet.vehicles[0].autopilot
        await mavsdk.add_any_connection(f"udpin://127.0.0.1:{port}")
        system = await mavsdk.first_autopilot(timeout_s=15.0)
        assert system is not None
        assert await system.get_system_id() == 1
        tel = TelemetryAsync(system)
        assert await first_matching(tel.subscribe_health_all_ok(), bool, 20.0)
        home = await first_matching(tel.subscribe_home(), timeout_s=10.0)
        assert home.latitude_deg == pytest.approx(ap.home[0], abs=1e-7)
        assert home.absolute_altitude_m == pytest.approx(ap.home[2], abs=0.01)

        param = ParamAsync(system)
        every = await param.get_all_params()
        assert len(every.int_params) + len(every.float_params) == len(ap.params.names())
        assert await param.get_param_int("NAV_DLL_ACT") == int(ap.params.get("NAV_DLL_ACT"))
        await param.set_param_int("NAV_DLL_ACT", 0)
        await param.set_param_float("MPC_XY_CRUISE", 3.0)
        assert ap.params.get("MPC_XY_CRUISE") == pytest.approx(3.0)
        assert await param.get_param_float("MPC_XY_CRUISE") == pytest.approx(3.0)

        corners = _square(ap.home)
        # mission_raw: upload, download, same items.
        raw = [
            RawItem(i, 6, 16, int(i == 0), 1, 0.0, 0.5, 0.0, math.nan,
                    math.floor(lat * 1e7 + 0.5), math.floor(lon * 1e7 + 0.5), ALT_M, 0)
            for i, (lat, lon) in enumerate(corners)
        ]
        mraw = MissionRawAsync(system)
        await mraw.upload_mission(raw)
        down = await mraw.download_mission()
        assert [(d.x, d.y, d.command) for d in down] == [(r.x, r.y, 16) for r in raw]

        # mission plugin: upload (replaces), download, same positions.
        plan = MissionPlan([
            MissionItem(latitude_deg=lat, longitude_deg=lon, relative_altitude_m=ALT_M,
                        speed_m_s=2.0, is_fly_through=True, acceptance_radius_m=0.5)
            for lat, lon in corners
        ])
        mission = MissionAsync(system)
        await mission.upload_mission(plan)
        got = await mission.download_mission()
        assert len(got.mission_items) == len(corners)
        for it, (lat, lon) in zip(got.mission_items, corners, strict=True):
            assert it.latitude_deg == pytest.approx(lat, abs=1e-7)
            assert it.longitude_deg == pytest.approx(lon, abs=1e-7)
            assert it.relative_altitude_m == pytest.approx(ALT_M, abs=1e-3)

        action = ActionAsync(system)
        await action.set_return_to_launch_altitude(12.0)  # param RTL_RETURN_ALT (default 60)
        assert ap.params.get("RTL_RETURN_ALT") == pytest.approx(12.0)
        await action.arm()
        assert await first_matching(tel.subscribe_armed(), bool, 10.0)
        await mission.start_mission()
        progress = await first_matching(mission.subscribe_mission_progress(),
                                lambda p: p.total > 0 and p.current == p.total, 60.0)
        assert progress is not None
        assert await mission.is_mission_finished()
        await action.return_to_launch()
        assert await first_matching(tel.subscribe_in_air(), lambda v: not v, 60.0) is not None
        assert await first_matching(tel.subscribe_armed(), lambda v: not v, 30.0) is not None
    mavsdk.destroy()

    rows = read_flight_log(tmp_path / "vehicle_1.csv")
    assert rows, "flight log is empty"
    h_lat, h_lon, h_alt = fleet.homes[0]
    pts = []
    for lat, lon in corners:
        n, e, _ = geodetic2ned(lat, lon, h_alt, h_lat, h_lon, h_alt)
        pts.append((e, n, ALT_M))
    # PX4: a mission started on the ground climbs vertically over home to the first
    # waypoint's altitude, then flies waypoint to waypoint.
    poly = np.array([(0.0, 0.0, 0.0), (0.0, 0.0, ALT_M), *pts])
    in_mission = [r for r in rows if r["mode"] == "AUTO_MISSION" and float(r["up_m"]) > 0.5]
    assert len(in_mission) > 20
    flown = np.array([[float(r["east_m"]), float(r["north_m"]), float(r["up_m"])]
                      for r in in_mission])
    worst = float(distance_to_polyline(flown, poly).max())
    print(f"worst distance of the flown path from the mission polyline: {worst:.3f} m")
    assert worst < TOLERANCE_M, f"flown path left the mission polyline by {worst:.2f} m"
    assert any(r["mode"] == "AUTO_RTL" for r in rows)
    assert rows[-1]["armed"] == "0"
