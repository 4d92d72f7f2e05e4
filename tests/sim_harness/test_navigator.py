"""PX4 navigator behaviour of the simulated vehicle, in virtual time (no sockets)."""

from __future__ import annotations

import numpy as np
import pytest

from sim_harness.autopilot import PX4Mode
from sim_harness.mission_items import (
    DO_SET_ACTUATOR,
    DO_SET_SERVO,
    NAV_LAND,
    NAV_RETURN_TO_LAUNCH,
)
from tests.sim_harness.autopilot_helpers import Run, cmd_item, make_ap, mission, wp


def _fly(items, params=None, timeout_s=200.0, **kw):
    ap = make_ap(params, **kw)
    assert ap.set_items(0, items) == 0
    assert ap.arm(True) == 0
    assert ap.start_mission(0) == 0
    run = Run(ap)
    run.until(lambda a: a.mission_finished, timeout_s)
    return ap, run


def test_mission_on_ground_climbs_vertically_to_first_waypoint_altitude():
    _ap, run = _fly(mission([(20, 0, 10), (20, 10, 10)]))
    assert "Climb to 10.0 meters above home" in run.texts()
    P = run.positions
    below = -P[:, 2] < 9.0  # until close to the first waypoint's altitude
    assert np.max(np.hypot(P[below, 0], P[below, 1])) < 0.2


def test_mission_end_holds_in_loiter():
    ap, run = _fly(mission([(10, 0, 5), (10, 5, 5)], accept_m=0.5))
    assert ap.mode == PX4Mode.AUTO_LOITER
    assert "Mission finished, loitering" in run.texts()
    run.for_(10.0)
    assert ap.armed and ap.in_air
    np.testing.assert_allclose(ap.true_pos_ned_m, [10, 5, -5], atol=0.3)


def test_mission_ending_with_land_lands_and_disarms_about_2s_after_touchdown():
    items = mission([(5, 0, 5)], accept_m=0.5)
    items.append(wp(1, 5, 3, 0, command=NAV_LAND))
    ap, run = _fly(items)
    assert run.until(lambda a: not a.armed, 60.0)
    t_landed = run.kinds("landed")[0].t_s
    t_disarm = run.kinds("disarmed")[0].t_s
    assert t_disarm - t_landed == pytest.approx(2.0, abs=0.1)
    assert ap.mode == PX4Mode.AUTO_MISSION
    np.testing.assert_allclose(ap.true_pos_ned_m[:2], [5, 3], atol=0.5)


def test_mission_ending_with_rtl_returns_home():
    items = mission([(15, 0, 5)], accept_m=0.5)
    items.append(cmd_item(1, NAV_RETURN_TO_LAUNCH))
    ap, run = _fly(items, params={"RTL_RETURN_ALT": 12.0})
    assert ap.mode == PX4Mode.AUTO_RTL
    assert run.until(lambda a: not a.armed, 120.0)
    P = run.positions
    assert -P[:, 2].min() >= 11.0  # climbed to RTL_RETURN_ALT
    assert np.hypot(*ap.true_pos_ned_m[:2]) < 1.0


def test_acceptance_radius_is_horizontal_and_hold_time_is_kept():
    # a waypoint straight above the previous: param2 is horizontal, NAV_MC_ALT_RAD vertical
    items = mission([(0, 0, 5), (0, 0, 9)], accept_m=0.5, hold_s=3.0)
    _ap, run = _fly(items, params={"NAV_MC_ALT_RAD": 0.3})
    reached = {e.seq: e.t_s for e in run.kinds("item_reached")}
    became_current = next(e.t_s for e in run.kinds("current_changed") if e.seq == 1)
    T, P = run.times, run.positions
    inside = (became_current < T) & (np.abs(-P[:, 2] - 9.0) <= 0.3)
    t_in = T[np.argmax(inside)]
    assert 2.9 <= reached[1] - t_in <= 3.3


def test_do_change_speed_sets_horizontal_speed_only():
    items = mission([(0, 0, 3), (0, 8, 3), (0, 8, 15)], speed_m_s=1.0, accept_m=0.5)
    _ap, run = _fly(items)
    V = run.velocities
    vxy = np.hypot(V[:, 0], V[:, 1])
    assert vxy.max() < 1.25
    assert -V[:, 2].min() > 2.5  # vertical leg at MPC_Z_V_AUTO_UP (3 m/s), not 1 m/s


@pytest.mark.parametrize(("spacing_m", "cap_m_s"), [(1.0, 0.62), (6.0, 3.0)])
def test_speed_cap_at_waypoints_from_spacing(spacing_m, cap_m_s):
    n = int(24 / spacing_m)
    pts = [(0, k * spacing_m, 5) for k in range(n + 1)]
    _ap, run = _fly(mission(pts, speed_m_s=10.0, accept_m=0.3))
    P, V = run.positions, run.velocities
    mid = (P[:, 1] > 6) & (P[:, 1] < 18)
    v_mid = np.hypot(V[mid, 0], V[mid, 1])
    assert np.median(v_mid) == pytest.approx(cap_m_s, rel=0.25)


def test_spacing_below_acceptance_radius_makes_it_stop_and_go_slowly():
    pts = [(0, k * 0.25, 5) for k in range(25)]
    _ap, run = _fly(mission(pts, speed_m_s=1.0, accept_m=0.3))
    reached = {e.seq: e.t_s for e in run.kinds("item_reached")}
    leg_time = reached[24] - reached[1]
    assert 5.75 / leg_time < 0.45  # far below the commanded 1 m/s


def test_too_small_acceptance_radius_misses_waypoints_and_backtracks():
    # waypoints every 0.25 m with param2 0.1 m and RTK-level position noise: some waypoints are
    # passed more than 10 cm away, never accepted, and the vehicle turns back for them
    pts = [(10, -3 + k * 0.25, 8) for k in range(25)]
    _ap, run = _fly(mission(pts, speed_m_s=1.0, accept_m=0.1), gps_noise_m=0.02)
    P, V = run.positions, run.velocities
    on_leg = (P[:, 1] > -2.5) & (P[:, 1] < 2.5) & (np.abs(P[:, 2] + 8) < 0.2)
    assert V[on_leg, 1].min() < -0.1  # moved backwards along the stroke
    wide = mission(pts, speed_m_s=1.0, accept_m=0.3)
    _, run_wide = _fly(wide, gps_noise_m=0.02)
    assert run.times[-1] > run_wide.times[-1]  # and took longer


@pytest.mark.parametrize("command, on, off, accept_servo, pwm_off", [
    (DO_SET_ACTUATOR, 1.0, -1.0, False, 1000),  # PX4: actuator set 1 -> output 5 (FUNC5 301)
    (DO_SET_SERVO, 1900, 1100, True, 1100),     # an autopilot that accepts DO_SET_SERVO
])
def test_mission_light_item_switches_light_between_waypoints(command, on, off, accept_servo,
                                                             pwm_off):
    arg = (lambda v: (v,)) if command == DO_SET_ACTUATOR else (lambda v: (5, v))
    items = [
        wp(0, 0, 0, 4, accept_m=0.5),
        cmd_item(1, command, *arg(on)),
        wp(2, 0, 6, 4, accept_m=0.5),
        cmd_item(3, command, *arg(off)),
        wp(4, 0, 8, 4, accept_m=0.5),
    ]
    ap, run = _fly(items, {"PWM_MAIN_FUNC5": 301}, accept_servo=accept_servo)
    lights = run.kinds("light_changed")
    assert [e.text for e in lights] == ["on", "off"]
    i_on, i_off = run.times.searchsorted([lights[0].t_s, lights[1].t_s])
    assert run.positions[i_on, 1] < 0.6 and run.positions[i_off, 1] > 5.4
    assert ap.light_pwm == {5: pwm_off} and not ap.light_on


def test_set_mission_current_jumps():
    ap = make_ap()
    ap.set_items(0, mission([(5, 0, 4), (10, 0, 4), (15, 0, 4)], accept_m=0.5))
    ap.arm(True)
    ap.start_mission(0)
    run = Run(ap)
    run.until(lambda a: a.mission_current_seq == 1, 60)
    assert ap.set_mission_current(0) == 0
    run.until(lambda a: a.mission_finished, 120)
    seqs = [e.seq for e in run.kinds("item_reached")]
    assert seqs.count(0) == 2 and seqs[-1] == 2
    assert ap.set_mission_current(7) == 2


def test_mission_upload_validation():
    ap = make_ap()
    from dataclasses import replace

    one = wp(0, 0, 0, 5)
    big = [replace(one, seq=i) for i in range(10001)]
    assert ap.validate_items(0, big) == 4
    bad_cmd = [cmd_item(0, 9999)]
    assert ap.validate_items(0, bad_cmd) == 3
    bad_seq = [wp(1, 0, 0, 5)]
    assert ap.validate_items(0, bad_seq) == 13
    assert ap.set_items(0, bad_cmd) == 3 and ap.get_items(0) == []
    ok = big[:10000]
    assert ap.set_items(0, ok) == 0 and len(ap.get_items(0)) == 10000
    assert ap.clear_items(255) == 0 and ap.get_items(0) == []


def test_large_acceptance_radius_cuts_corners():
    """param2 1 m cuts the square's corners (PX4: ~40 cm; the sim cuts at least that)."""
    from tests.sim_harness import fidelity as fid

    sq = fid.square_ned()
    cut = {}
    for accept in (0.3, 1.0):
        r = fid.fly_mission(fid.densify(sq, 0.25), speed_m_s=1.0, accept_m=accept)
        cut[accept] = min(
            np.linalg.norm(r.pos_ned_m - sq[1], axis=1).min(),
            np.linalg.norm(r.pos_ned_m - sq[3], axis=1).min(),
        )
    assert cut[1.0] >= 0.35
    assert cut[1.0] > cut[0.3] + 0.2


@pytest.mark.parametrize("frame", [6, 5])
def test_home_altitude_reestimation_shifts_relative_frame_only(frame):
    """PX4 re-estimates home altitude for ~120 s after take-off on noisy GPS: relative-altitude
    items move with it (up to +-1.5 m seen), AMSL items do not."""
    from dataclasses import replace

    from tests.sim_harness.autopilot_helpers import HOME

    pts = [(k * 5.0, 0, 10) for k in range(25)]
    items = mission(pts, speed_m_s=2.0, accept_m=1.0)
    if frame == 5:
        items = [replace(it, frame=5, z=it.z + HOME[2]) for it in items]
    shifts = []
    for seed in (1, 2, 3):
        _, run = _fly(items, home_alt_reestimation_m=1.5, rng=np.random.default_rng(seed))
        late = run.times > run.times[-1] - 20.0
        shifts.append(abs(float(np.median(-run.positions[late, 2])) - 10.0))
    if frame == 6:
        assert max(shifts) > 0.3 and max(shifts) <= 1.55
    else:
        assert max(shifts) < 0.02


def test_mission_actuator_item_without_a_peripheral_function_changes_no_output():
    """PX4: DO_SET_ACTUATOR runs, but with every PWM_MAIN_FUNCn at its default (0 beyond the
    motors) no output changes and there is no light."""
    items = [
        wp(0, 0, 0, 4, accept_m=0.5),
        cmd_item(1, DO_SET_ACTUATOR, 1.0),
        wp(2, 0, 6, 4, accept_m=0.5),
    ]
    ap, run = _fly(items)
    assert ap.actuator_sets[0] == 1.0  # the item ran
    assert run.kinds("light_changed") == [] and ap.light_pwm == {} and not ap.light_on
    assert ap.outputs_us[4:] == [0] * 12 and ap.outputs_us[:4] == [1500] * 4
