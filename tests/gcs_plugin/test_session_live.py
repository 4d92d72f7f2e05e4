"""Live following through the session: pen samples move a simulated drone; hand loss holds it."""

from __future__ import annotations

import asyncio
import time

import numpy as np
import pytest

from gcs_plugin.links.px4 import PX4Link
from gcs_plugin.operator.commands import OperatorCommand
from gcs_plugin.operator.executor import SwarmExecutor
from gcs_plugin.operator.live import LiveLoop
from gcs_plugin.operator.live_config import LiveConfig
from gcs_plugin.operator.session import Session, SessionState
from gcs_plugin.sim_fleet import ThreadedFleet
from mission.canvas import canvas_to_enu, pixels_to_canvas
from mission.config import PlanConfig
from mission.model import GeoPoint
from sim_harness.ports import free_udp_ports

pytestmark = pytest.mark.timeout(120)


def test_follow_mode_tracks_the_pen_and_holds_when_the_hand_is_lost():
    asyncio.run(asyncio.wait_for(_follow(), 100))


async def _follow():
    ports = free_udp_ports(1)
    with ThreadedFleet(n_vehicles=1, ports=ports, speedup=1.0, telemetry_hz=20.0) as fleet:
        cfg = LiveConfig(plan=PlanConfig(origin=GeoPoint(*fleet.homes[0])), takeoff_alt_m=5.0)
        session = Session((640, 480))
        ex = SwarmExecutor([PX4Link(f"udpin://0.0.0.0:{ports[0]}", telemetry_rate_hz=20.0)],
                           cfg, session)
        loop = LiveLoop(session, ex)
        t0 = time.monotonic()

        def cmd(kind, pen=None):
            loop.command(OperatorCommand(kind, time.monotonic() - t0, pen, 0.55))

        try:
            await ex.connect()
            loop.start()
            cmd("takeoff")
            await loop.wait_idle(40)
            cmd("toggle_follow")
            assert session.state is SessionState.FOLLOWING
            await loop.wait_idle(10)
            pen = (420.0, 240.0)  # right of centre, mid-height of the image
            goal = canvas_to_enu(np.column_stack([pixels_to_canvas(np.array([pen]), (640, 480),
                                                                   6.0), [0.0]]),
                                 cfg.plan.heading_deg, cfg.plan.base_alt_m)[0]
            name = ex.links[0].name
            dist = None
            for _ in range(200):  # 10 s of pen samples at 20 Hz
                cmd("pen", pen)
                await asyncio.sleep(0.05)
                rows = ex.recorders[name].rows
                if rows:
                    p = np.array([rows[-1][k] for k in ("east_m", "north_m", "up_m")])
                    dist = float(np.linalg.norm(p - goal))
                    if dist < 0.3:
                        break
            assert dist is not None and dist < 0.3, dist
            cmd("hand_lost")
            await loop.wait_idle(15)
            status = None
            async for st in ex.links[0].statuses():
                status = st
                if st.flight_mode == "AUTO.LOITER":
                    break
            assert status.flight_mode == "AUTO.LOITER"
            cmd("land")
            await loop.wait_idle(40)
            assert session.state is SessionState.LANDED
        finally:
            await loop.stop()
            await ex.close()
