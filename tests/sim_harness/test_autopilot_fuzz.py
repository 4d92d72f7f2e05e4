"""Any sequence of commands leaves the simulated vehicle in a sane state (no exception, finite
state, never below ground, MAV_RESULT codes only)."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from sim_harness.autopilot import PX4Mode
from tests.sim_harness.autopilot_helpers import HOME, make_ap, mission

_MODES = [m.value for m in PX4Mode] + [(9, 0), (4, 9)]

commands = st.one_of(
    st.tuples(st.just("arm"), st.booleans(), st.booleans()),
    st.tuples(
        st.just("takeoff"), st.one_of(st.none(), st.one_of(st.floats(-5, 30), st.just(math.nan)))
    ),
    st.tuples(st.just("land")),
    st.tuples(st.just("rtl")),
    st.tuples(st.just("hold")),
    st.tuples(st.just("mode"), st.sampled_from(_MODES)),
    st.tuples(st.just("mission"), st.integers(-1, 5)),
    st.tuples(st.just("current"), st.integers(-1, 5)),
    st.tuples(st.just("reposition"), st.floats(-50, 50), st.floats(-50, 50), st.floats(-5, 30)),
    st.tuples(st.just("speed"), st.one_of(st.floats(-2, 15), st.just(math.nan))),
    st.tuples(st.just("servo"), st.integers(-1, 20), st.integers(-10, 3100)),
    st.tuples(st.just("offboard"), st.floats(-20, 20), st.floats(-20, 20), st.floats(-15, 1)),
    st.tuples(st.just("gps"), st.booleans()),
    st.tuples(st.just("battery"), st.floats(0, 1)),
    st.tuples(st.just("heartbeat")),
    st.tuples(st.just("upload"), st.integers(0, 4)),
    st.tuples(st.just("clear"), st.sampled_from([0, 1, 2, 255])),
)


def _apply(ap, cmd) -> int | None:
    kind = cmd[0]
    if kind == "arm":
        return ap.arm(cmd[1], force=cmd[2])
    if kind == "takeoff":
        return ap.takeoff(cmd[1])
    if kind == "land":
        return ap.land()
    if kind == "rtl":
        return ap.return_to_launch()
    if kind == "hold":
        return ap.hold()
    if kind == "mode":
        return ap.set_mode(*cmd[1])
    if kind == "mission":
        return ap.start_mission(cmd[1])
    if kind == "current":
        return ap.set_mission_current(cmd[1])
    if kind == "reposition":
        from sim_harness.geodesy import ned2geodetic

        lat, lon, alt = ned2geodetic(cmd[1], cmd[2], -cmd[3], *HOME)
        return ap.reposition(lat, lon, alt)
    if kind == "speed":
        return ap.change_speed(cmd[1])
    if kind == "servo":
        return ap.set_servo(cmd[1], cmd[2])
    if kind == "offboard":
        ap.offboard_setpoint(pos_ned_m=(cmd[1], cmd[2], cmd[3]))
        return None
    if kind == "gps":
        ap.inject_gps_loss(cmd[1])
        return None
    if kind == "battery":
        ap.inject_battery(cmd[1])
        return None
    if kind == "heartbeat":
        ap.gcs_heartbeat()
        return None
    if kind == "upload":
        pts = [(5.0 * k, 2.0, 4.0) for k in range(cmd[1] + 1)]
        return ap.set_items(0, mission(pts, accept_m=0.5))
    return ap.clear_items(cmd[1])


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.tuples(commands, st.floats(0.0, 4.0)), min_size=1, max_size=12))
def test_random_command_sequences_keep_the_vehicle_sane(seq):
    ap = make_ap()
    for cmd, seconds in seq:
        res = _apply(ap, cmd)
        assert res is None or res in (0, 1, 2, 3, 4, 5, 13)
        for _ in range(int(seconds / 0.05)):
            for ev in ap.step(0.05):
                assert ev.kind in {
                    "item_reached",
                    "current_changed",
                    "statustext",
                    "mode_changed",
                    "landed",
                    "disarmed",
                    "armed",
                    "failsafe",
                    "light_changed",
                }
        p = ap.true_pos_ned_m
        assert np.all(np.isfinite(p)) and np.all(np.isfinite(ap.vel_ned_m_s))
        assert p[2] <= 1e-9
        assert math.isfinite(ap.lat_deg) and math.isfinite(ap.battery_voltage_v)
        assert isinstance(ap.mode, PX4Mode) and ap.landed_state in (1, 2, 3, 4)
