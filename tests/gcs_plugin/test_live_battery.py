"""The live loop's battery checks (`gcs_plugin.operator.battery_checks`) against simulated PX4
vehicles over UDP: before arming (take-off + landing + reserve) and before each painting
(transit + trajectory + landing + reserve, on the latest report)."""

from __future__ import annotations

import asyncio
import contextlib
from dataclasses import replace

import pytest

from gcs_plugin.errors import BatteryRefused, UsageError
from gcs_plugin.links.base import BatterySample
from gcs_plugin.links.px4 import PX4Link
from gcs_plugin.operator.commands import OperatorCommand
from gcs_plugin.operator.executor import SwarmExecutor
from gcs_plugin.operator.live import LiveLoop
from gcs_plugin.operator.live_config import LiveConfig
from gcs_plugin.operator.session import Session, SessionState
from gcs_plugin.preflight.battery import battery_verdict
from mission.config import PlanConfig, SafetyLimits
from mission.model import GeoPoint
from mission.safety import hover_flight_time_s
from tests.gcs_plugin.sim_helpers import async_test, sim_links

pytestmark = pytest.mark.timeout(90)


class SilentBatteryLink(PX4Link):
    """A real PX4Link whose battery stream never yields: MAVSDK derives a battery report from
    SYS_STATUS, which the simulated vehicle must send to pass the pre-flight checks, so a
    vehicle that reports no battery cannot be made on the vehicle side."""

    async def _never(self):
        await self.position_hub.wait_for(lambda _s: False, 3600.0)
        yield  # pragma: no cover

    def batteries(self):
        return self._never()


@contextlib.asynccontextmanager
async def live(n: int, *, faults: str | None = None, silent: tuple[int, ...] = (), **cfg_kw):
    """n simulated vehicles, a SwarmExecutor connected to them and a running LiveLoop."""
    async with sim_links(n, speedup=5.0, faults=faults, connect=False) as (fleet, links):
        links = [SilentBatteryLink(x.url, system_id=k + 1) if k in silent else x
                 for k, x in enumerate(links)]
        cfg = LiveConfig(plan=PlanConfig(origin=GeoPoint(*fleet.homes[0])), **cfg_kw)
        session = Session((640, 480))
        ex = SwarmExecutor(links, cfg, session)
        loop = LiveLoop(session, ex)
        t = [0.0]

        def cmd(kind: str, pen=None) -> None:
            t[0] += 0.033
            loop.command(OperatorCommand(kind, t[0], pen, 0.5 if pen else None, source="mouse"),
                         "mouse")

        try:
            await ex.connect(20.0)
            loop.start()
            yield fleet, ex, loop, session, cmd
        finally:
            await loop.stop()
            await ex.close()


def _armed(fleet) -> list[bool]:
    return [v.autopilot.armed for v in fleet.vehicles]


@async_test
async def test_low_battery_on_one_vehicle_refuses_takeoff_none_armed():
    # 200 s endurance, 25 % reserve: take-off to 5 m + landing takes 5/1.5 + 5/0.7 = 10.5 s;
    # vehicle 2 at 27 % has 200 * (0.27 - 0.25) = 4 s.
    async with live(2, faults="2:battery=0.27@0", endurance_s=200.0,
                    battery_reserve_frac=0.25) as (fleet, ex, loop, session, cmd):
        cmd("takeoff")
        await loop.wait_idle(30)
        assert session.state is SessionState.LANDED
        reason = session.last_refusal.reason
        assert "take-off failed" in reason and "px4:2" in reason and "px4:1" not in reason
        assert "battery margin too small" in reason and "27%" in reason and "leaves 4 s" in reason
        assert _armed(fleet) == [False, False]
        rows = [r for rec in ex.recorders.values() for r in rec.rows]
        assert rows and not any(r["armed"] for r in rows)
        check = ex.battery_checks[-1]
        assert check["check"] == "takeoff" and check["ok"] is False
        v1, v2 = check["vehicles"]["px4:1"], check["vehicles"]["px4:2"]
        assert v1["ok"] is True and v1["remaining_frac"] > 0.99
        assert v1["required_s"] == pytest.approx(5 / 1.5 + 5 / 0.7, abs=0.01)
        assert v2["ok"] is False and v2["remaining_frac"] == pytest.approx(0.27, abs=0.01)
        assert v2["available_s"] == pytest.approx(4.0, abs=0.5)


@async_test
async def test_full_battery_takes_off():
    async with live(2) as (fleet, ex, loop, session, cmd):
        cmd("takeoff")
        await loop.wait_idle(40)
        assert session.state is SessionState.AIRBORNE, session.last_refusal
        assert _armed(fleet) == [True, True]
        assert all(v.autopilot.alt_rel_home_m > 4.5 for v in fleet.vehicles)
        check = ex.battery_checks[-1]
        assert check["check"] == "takeoff" and check["ok"] is True
        assert all(r["ok"] and r["available_s"] == pytest.approx(900 * 0.75, abs=10)
                   for r in check["vehicles"].values())


@async_test
async def test_vehicle_without_battery_report_refuses_takeoff():
    async with live(2, silent=(1,), battery_timeout_s=1.0) as (fleet, ex, loop, session, cmd):
        cmd("takeoff")
        await loop.wait_idle(20)
        assert session.state is SessionState.LANDED
        reason = session.last_refusal.reason
        assert "px4:2" in reason and "no battery report within 1 s" in reason, reason
        assert _armed(fleet) == [False, False]
        assert ex.battery_checks[-1]["vehicles"]["px4:2"] is None


async def _set_charge(fleet, link, frac: float) -> None:
    """Inject a charge into the simulated vehicle and wait until the link reports it."""
    fleet.vehicles[0].autopilot.inject_battery(frac)
    async with asyncio.timeout(10):
        async for b in link.batteries():
            if b.remaining_frac is not None and abs(b.remaining_frac - frac) < 0.01:
                return


@async_test
async def test_painting_that_does_not_fit_the_charge_is_refused_one_that_fits_flies():
    # 60 s endurance, 25 % reserve. At 40 % the painting has 9 s; landing from its top (≥ 5 m
    # up, at 0.7 m/s) alone takes longer. At full charge (45 s) it fits.
    async with live(1, mode="mission", endurance_s=60.0, battery_reserve_frac=0.25,
                    settle_s=1.0) as (fleet, ex, loop, session, cmd):
        cmd("takeoff")
        await loop.wait_idle(40)
        assert session.state is SessionState.AIRBORNE, session.last_refusal
        link = ex.links[0]
        await _set_charge(fleet, link, 0.40)
        for k in range(8):
            cmd("draw", (280.0 + 10 * k, 240.0))
        cmd("pen_up")
        cmd("confirm")
        await loop.wait_idle(30)
        assert session.state is SessionState.DRAWING
        reason = session.last_refusal.reason
        assert "plan rejected" in reason and "px4:1" in reason and "40%" in reason, reason
        assert "battery margin too small" in reason and "leaves 9 s" in reason
        assert len(session.strokes) == 1          # the drawing is kept
        assert ex.paintings == []                 # nothing flown ...
        assert fleet.vehicles[0].autopilot.get_items(0) == []  # ... nor uploaded
        check = ex.battery_checks[-1]
        assert check["check"] == "painting" and check["ok"] is False
        rec = check["vehicles"][link.name]
        assert rec["required_s"] > rec["available_s"] == pytest.approx(9.0, abs=0.5)
        assert _armed(fleet) == [True] and fleet.vehicles[0].autopilot.alt_rel_home_m > 4.5

        await _set_charge(fleet, link, 1.0)
        cmd("confirm")
        await loop.wait_idle(60)
        assert len(session.flown) == 1, (session.state, session.last_refusal, loop.errors)
        assert ex.paintings[-1].ok
        bat = ex.paintings[-1].summary["battery"][link.name]
        assert bat["ok"] is True and bat["remaining_frac"] > 0.98
        assert bat["required_s"] == pytest.approx(rec["required_s"], abs=0.5)  # hover drift
        assert fleet.vehicles[0].autopilot.get_items(0)


def test_voltage_only_report_passes_unchecked():
    limits = SafetyLimits(endurance_s=100.0, battery_reserve_frac=0.25)
    rec = battery_verdict("v", 1, BatterySample(0.0, 15.2, None), hover_flight_time_s(5, limits),
                          limits)
    assert rec["checked"] is False and rec["voltage_v"] == pytest.approx(15.2)
    with pytest.raises(BatteryRefused, match="vehicle v: battery check failed: vehicle 1") as ei:
        battery_verdict("v", 1, BatterySample(0.0, 15.2, 0.3), hover_flight_time_s(5, limits),
                        limits)
    assert ei.value.record["ok"] is False and ei.value.record["available_s"] == pytest.approx(5)


def test_live_config_battery_options():
    plan = PlanConfig(origin=GeoPoint(47.0, 8.0, 400.0))
    cfg = LiveConfig(plan=plan)
    assert (cfg.endurance_s, cfg.battery_reserve_frac, cfg.battery_timeout_s) == (900.0, 0.25,
                                                                                 10.0)
    assert cfg.battery_limits().descent_speed_m_s == plan.limits.descent_speed_m_s
    assert replace(cfg, endurance_s=None).battery_limits() is None
    for bad in ({"endurance_s": 0.0}, {"battery_reserve_frac": 1.0}, {"battery_timeout_s": 0}):
        with pytest.raises(UsageError):
            LiveConfig(plan=plan, **bad)


def test_run_rejects_bad_battery_options(tmp_path):
    from gcs_plugin.cli.main import main

    rec = tmp_path / "none.jsonl"
    assert main(["run", "--recording", str(rec), "--sim", "1", "--battery-reserve", "1.0"]) == 2
    assert main(["run", "--recording", str(rec), "--sim", "1", "--endurance-s", "-5"]) == 2


@async_test
async def test_unknown_charge_passes_takeoff_check_unchecked():
    # Vehicle 2 reports its charge as unknown (MAVLink battery_remaining -1; MAVSDK 4 passes it
    # on as remaining_percent -1.0): the take-off check lets it through, recorded unchecked.
    async with live(2, faults="2:battery_unknown", endurance_s=200.0,
                    battery_reserve_frac=0.25) as (fleet, ex, loop, session, cmd):
        cmd("takeoff")
        await loop.wait_idle(40)
        assert session.state is SessionState.AIRBORNE, session.last_refusal
        assert _armed(fleet) == [True, True]
        check = ex.battery_checks[-1]
        assert check["check"] == "takeoff" and check["ok"] is True
        v1, v2 = check["vehicles"]["px4:1"], check["vehicles"]["px4:2"]
        assert v1["checked"] is True and v1["ok"] is True
        assert v2["checked"] is False and v2["remaining_frac"] is None, v2
        assert 14.0 < v2["voltage_v"] < 17.0
        assert v2["required_s"] == pytest.approx(5 / 1.5 + 5 / 0.7, abs=0.01)
        assert ex.battery_latest["px4:2"].remaining_frac is None
