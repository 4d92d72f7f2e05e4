"""One source of defaults (issue 19): what `fly`, `run`, `demo`, `replay` and `plan` take when an
option is not given agrees with the configurations they fly (`FlyOptions`, `LiveConfig`,
`DemoConfig`) and with `gcs_plugin.flight_defaults`. Each value is read from where the user meets
it (the parsers) and from each dataclass on its own, so one of them drifting (a literal written
again in one place) fails here."""

from __future__ import annotations

import pytest

from gcs_plugin import flight_defaults as fd
from gcs_plugin.cli.main import build_parser
from gcs_plugin.cli.run_cmd import check_run_args
from gcs_plugin.cli.run_cmd import live_config as run_live_config
from gcs_plugin.demo.config import DemoConfig
from gcs_plugin.demo.show import live_config as demo_live_config
from gcs_plugin.operator.live_config import LiveConfig
from gcs_plugin.swarm.fly_options import FlyOptions
from mission.config import PlanConfig, SafetyLimits
from mission.model import GeoPoint
from mission.swarm import SwarmConfig

ORIGIN = GeoPoint(47.397742, 8.545594, 488.0)


def _parse(*argv: str):
    return build_parser().parse_args(list(argv))


@pytest.fixture(scope="module")
def cli():
    """Each command's parsed defaults (nothing runs)."""
    run = _parse("run", "--camera", "0", "--sim", "1")
    check_run_args(run)  # fills in the outdoor canvas width
    return {
        "fly": _parse("fly", "plans", "--ports", "14540"),
        "run": run,
        "demo": _parse("demo"),
        "replay": _parse("replay", "s.jsonl"),
        "plan": _parse("plan", "d.json", "--origin", "47.4,8.5,488", "--out", "out"),
    }


@pytest.fixture(scope="module")
def live():
    return LiveConfig(plan=PlanConfig(origin=ORIGIN))


def test_mode_drag_corridor_agree_between_fly_run_and_the_configurations(cli, live):
    fly, run = cli["fly"], cli["run"]
    opts = FlyOptions()
    assert fly.mode == run.mode == live.mode == opts.mode == fd.MODE
    assert fly.drag == live.drag_coeff == opts.drag_coeff == DemoConfig().drag_coeff \
        == fd.DRAG_PER_S
    # fly's corridor is derived from the plan's separation and the buffer; for the outdoor
    # minimum it is the configurations' default corridor
    assert fly.corridor is None
    fly_corridor = fd.corridor_for(opts.min_separation_m, fly.separation_buffer)
    assert fly_corridor == live.corridor_m == opts.corridor_m == fd.CORRIDOR_M
    assert run_live_config(run, ORIGIN).corridor_m == fly_corridor


def test_offboard_stream_timing_and_battery_agree(cli, live):
    fly, run, plan = cli["fly"], cli["run"], cli["plan"]
    opts, limits = FlyOptions(), SafetyLimits()
    assert fly.offboard_rate == live.rate_hz == opts.offboard_rate_hz == fd.OFFBOARD_RATE_HZ
    assert live.max_acc_m_s2 == opts.offboard_max_acc_m_s2 == DemoConfig().max_acc_m_s2
    assert live.transit_speed_m_s == opts.transit_speed_m_s == DemoConfig().transit_speed_m_s
    assert fly.timeout == live.mission_timeout_s == opts.timeout_s
    assert fly.endurance_s == run.endurance_s == plan.endurance_s == live.endurance_s \
        == opts.endurance_s == limits.endurance_s
    assert fly.battery_reserve == run.battery_reserve == plan.battery_reserve \
        == live.battery_reserve_frac == opts.battery_reserve_frac == limits.battery_reserve_frac
    assert live.battery_timeout_s == opts.battery_timeout_s
    assert fly.separation_buffer == opts.separation_buffer_m
    assert fly.timing_tolerance == opts.timing_tolerance_s
    assert fly.require_fix == run.require_fix == opts.require_fix
    assert fly.fix_wait == run.fix_wait == opts.fix_wait_s
    assert plan.min_separation == opts.min_separation_m == SwarmConfig().min_separation_m


def test_painting_defaults_agree_between_run_demo_replay_and_plan(cli):
    run, demo, replay, plan = cli["run"], cli["demo"], cli["replay"], cli["plan"]
    assert run.speed == demo.speed == replay.speed == plan.speed == DemoConfig().speed_m_s \
        == PlanConfig(origin=ORIGIN).speed_m_s
    assert run.canvas_width == plan.canvas_width == DemoConfig().canvas_width_m \
        == PlanConfig(origin=ORIGIN).canvas_width_m
    # demo and replay fly the mode whose streamed schedule the flight is measured against
    assert replay.mode == fd.MEASURED_MODE == "offboard"
    assert DemoConfig().telemetry_hz == fd.TELEMETRY_HZ


def test_run_and_demo_build_the_same_outdoor_swarm(cli, live):
    """The configurations `run` and `demo` fly with (the mode aside): same plan placement and
    speed, same formation, spacing and transits, same stream, corridor and hover."""
    ran = run_live_config(cli["run"], ORIGIN)
    shown = demo_live_config(DemoConfig(), ORIGIN)
    assert shown.mode == fd.MEASURED_MODE and ran.mode == fd.MODE
    for a in ("speed_m_s", "canvas_width_m", "base_alt_m", "heading_deg", "takeoff",
              "end_action"):
        assert getattr(ran.plan, a) == getattr(shown.plan, a), a
    for a in ("formation", "spacing_m", "transit_speed_m_s", "min_separation_m"):
        assert getattr(ran.swarm, a) == getattr(shown.swarm, a), a
    for a in ("rate_hz", "max_acc_m_s2", "drag_coeff", "transit_speed_m_s", "corridor_m",
              "takeoff_alt_m", "settle_s", "start_lead_s"):
        assert getattr(ran, a) == getattr(shown, a) == getattr(live, a), a
    assert ran.swarm.formation == DemoConfig().formation
    assert ran.swarm.spacing_m == DemoConfig().formation_spacing_m
    # the hover after take-off is the canvas bottom
    assert ran.takeoff_alt_m == ran.plan.base_alt_m
