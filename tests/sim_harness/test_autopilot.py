"""Commander behaviour of the simulated PX4: modes, arming, commands, failsafes, state."""

from __future__ import annotations

import math

import numpy as np
import pymap3d
import pytest

from sim_harness.autopilot import Autopilot, PX4Mode
from sim_harness.errors import SimConfigError
from sim_harness.mission_items import (
    FRAME_GLOBAL_RELATIVE_ALT_INT,
    NAV_FENCE_CIRCLE_INCLUSION,
    SimMissionItem,
)
from tests.sim_harness.autopilot_helpers import HOME, Run, make_ap, mission


def _airborne(params=None, alt_m=5.0, **kw) -> tuple[Autopilot, Run]:
    ap = make_ap(params, **kw)
    assert ap.arm(True) == 0
    assert ap.takeoff(alt_m) == 0
    run = Run(ap)
    assert run.until(lambda a: a.mode == PX4Mode.AUTO_LOITER, 30.0)
    run.for_(2.0)
    return ap, run


def test_px4_custom_mode_encoding():
    assert PX4Mode.AUTO_MISSION.custom_mode == (4 << 16) | (4 << 24)
    assert PX4Mode.OFFBOARD.custom_mode == 6 << 16
    assert PX4Mode.from_custom(4, 3) is PX4Mode.AUTO_LOITER
    assert PX4Mode.from_custom(3, 0) is PX4Mode.POSCTL
    assert PX4Mode.from_custom(9, 0) is None


def test_initial_state_on_ground_at_home():
    ap = make_ap()
    assert ap.home == HOME
    assert not ap.armed and not ap.in_air and ap.landed_state == 1
    assert ap.lat_deg == pytest.approx(HOME[0]) and ap.alt_amsl_m == pytest.approx(HOME[2])
    assert ap.gps_fix_type == 3 and ap.sensors_healthy
    assert ap.battery_remaining_frac == 1.0 and ap.battery_voltage_v > 16.0


def test_takeoff_holds_at_takeoff_altitude_and_reports_states():
    ap = make_ap()
    assert ap.takeoff() == 1  # disarmed
    ap.arm(True)
    assert ap.takeoff() == 0
    run = Run(ap)
    assert run.until(lambda a: a.landed_state == 3, 5.0)
    assert run.until(lambda a: a.mode == PX4Mode.AUTO_LOITER, 30.0)
    run.for_(5.0)
    assert ap.alt_rel_home_m == pytest.approx(2.5, abs=0.15)  # MIS_TAKEOFF_ALT
    assert ap.landed_state == 2 and ap.in_air


def test_takeoff_climb_rate_is_mpc_tko_speed():
    _ap, run = _airborne(alt_m=8.0)
    assert -run.velocities[:, 2].min() == pytest.approx(1.5, abs=0.2)


def test_land_then_disarm_after_com_disarm_land():
    ap, run = _airborne({"COM_DISARM_LAND": 4.0})
    assert ap.land() == 0
    assert run.until(lambda a: not a.armed, 60.0)
    landed = run.kinds("landed")[0].t_s
    assert run.kinds("disarmed")[0].t_s - landed == pytest.approx(4.0, abs=0.1)
    assert "Disarmed by landing" in run.texts()


def test_landing_slows_down_near_ground():
    ap, _run = _airborne(alt_m=15.0)
    ap.land()
    run2 = Run(ap)
    run2.until(lambda a: not a.in_air, 60.0)
    P, V = run2.positions, run2.velocities
    high = -P[:, 2] > 11
    low = (-P[:, 2] < 4) & (-P[:, 2] > 0.5)
    assert V[high, 2].max() == pytest.approx(1.5, abs=0.2)  # MPC_Z_VEL_MAX_DN
    assert V[low, 2].max() == pytest.approx(0.7, abs=0.1)  # MPC_LAND_SPEED


def test_disarm_in_air_is_refused_unless_forced():
    ap, run = _airborne()
    assert ap.arm(False) == 1 and ap.armed
    assert ap.arm(False, force=True) == 0 and not ap.armed
    run.until(lambda a: not a.in_air, 30.0)  # falls
    assert ap.true_pos_ned_m[2] == pytest.approx(0.0)


def test_preflight_auto_disarm_after_com_disarm_prflt():
    ap = make_ap()
    ap.arm(True)
    run = Run(ap)
    assert run.until(lambda a: not a.armed, 20.0)
    assert ap.t_s == pytest.approx(10.0, abs=0.05)


def test_manual_modes_are_refused_without_rc_and_unknown_modes_unsupported():
    ap = make_ap()
    assert ap.set_mode(3, 0) == 1
    assert ap.set_mode(8, 0) == 3
    assert ap.mode == PX4Mode.AUTO_LOITER


def test_hold_stops_at_the_braking_point():
    ap, run = _airborne()
    alt = ap.alt_amsl_m
    from sim_harness.geodesy import ned2geodetic

    tlat, tlon, _ = ned2geodetic(40.0, 0.0, 0.0, *HOME)
    assert ap.reposition(tlat, tlon, alt, speed_m_s=4.0) == 0
    assert ap.mode == PX4Mode.AUTO_LOITER
    run.until(lambda a: a.true_pos_ned_m[0] > 10.0, 30.0)
    assert ap.hold() == 0
    n_at_hold = ap.true_pos_ned_m[0]
    v_at_hold = ap.vel_ned_m_s[0]
    run.for_(10.0)
    # PX4 brakes within its jerk/acceleration limits: ~8.7 m from 4 m/s with the defaults
    from sim_harness.position_smoothing import max_speed_from_distance

    d = np.linspace(0, 20, 2001)
    brake = d[np.argmax([max_speed_from_distance(4.0, 3.0, x, 0.0) >= v_at_hold for x in d])]
    assert ap.true_pos_ned_m[0] == pytest.approx(n_at_hold + brake, abs=1.5)
    run.for_(10.0)
    assert np.linalg.norm(ap.vel_ned_m_s) < 0.05
    assert ap.true_pos_ned_m[0] == pytest.approx(n_at_hold + brake, abs=1.5)
    # the reported position (no GPS noise here: estimate = truth) is the true one in WGS84,
    # converted here by pymap3d itself. The sim converts through a linear map at home (metres
    # per degree over 100 m), off by 0.15 mm at the 17 m flown: 1 mm; a wrong origin, axis or
    # unit, or a stale report, is off by metres.
    true_lat, true_lon, true_alt = pymap3d.ned2geodetic(*ap.true_pos_ned_m, *HOME)
    off_n, off_e, off_d = pymap3d.geodetic2ned(
        ap.lat_deg, ap.lon_deg, ap.alt_amsl_m, true_lat, true_lon, true_alt
    )
    assert math.hypot(off_n, off_e) < 1e-3 and abs(off_d) < 1e-3, (off_n, off_e, off_d)


def test_reposition_flies_to_the_point_and_holds():
    ap, run = _airborne()
    from sim_harness.geodesy import ned2geodetic

    tlat, tlon, talt = ned2geodetic(8.0, -6.0, -7.0, *HOME)
    assert ap.reposition(tlat, tlon, talt) == 0
    run.for_(20.0)
    np.testing.assert_allclose(ap.true_pos_ned_m, [8.0, -6.0, -7.0], atol=0.1)
    assert ap.reposition(math.nan, math.nan, HOME[2] + 4.0) == 0  # altitude only
    run.for_(10.0)
    np.testing.assert_allclose(ap.true_pos_ned_m, [8.0, -6.0, -4.0], atol=0.1)


def test_change_speed_applies_to_reposition():
    ap, run = _airborne()
    from sim_harness.geodesy import ned2geodetic

    tlat, tlon, talt = ned2geodetic(60.0, 0.0, -5.0, *HOME)
    ap.reposition(tlat, tlon, talt)
    assert ap.change_speed(2.0) == 0
    run.for_(15.0)
    assert np.hypot(*ap.vel_ned_m_s[:2]) == pytest.approx(2.0, abs=0.15)


def test_rtl_climbs_returns_and_lands():
    ap, run = _airborne({"RTL_RETURN_ALT": 15.0, "RTL_DESCEND_ALT": 10.0})
    from sim_harness.geodesy import ned2geodetic

    tlat, tlon, talt = ned2geodetic(20.0, 20.0, -5.0, *HOME)
    ap.reposition(tlat, tlon, talt)
    run.for_(25.0)
    assert ap.return_to_launch() == 0
    rtl = Run(ap)
    assert rtl.until(lambda a: not a.armed, 120.0)
    P = rtl.positions
    assert -P[:, 2].max() <= 5.5 and -P[:, 2].min() >= 14.5
    dist = np.hypot(P[:, 0], P[:, 1])
    returning = (dist < dist[0] - 1.0) & (dist > 2.0)
    assert np.all(-P[returning, 2] > 14.0)  # flew home only after the climb
    assert np.hypot(*ap.true_pos_ned_m[:2]) < 0.5


def test_servo_sets_light_state_and_events():
    assert make_ap().set_servo(9, 1900) == 3  # PX4: DO_SET_SERVO unsupported
    ap = make_ap(accept_servo=True)
    assert ap.set_servo(9, 1900) == 0
    assert ap.light_on and ap.light_pwm == {9: 1900}
    ev = ap.step(0.02)
    assert [(e.kind, e.seq, e.text) for e in ev] == [("light_changed", 9, "on")]
    assert ap.set_servo(9, 1000) == 0 and not ap.light_on
    assert ap.set_servo(0, 1500) == 2 and ap.set_servo(3, 5000) == 2


def test_offboard_needs_a_stream_before_the_switch():
    ap, _run = _airborne()
    assert ap.set_mode(6, 0) == 1
    ap.offboard_setpoint(pos_ned_m=(0.0, 0.0, -5.0))
    assert ap.set_mode(6, 0) == 0 and ap.mode == PX4Mode.OFFBOARD


def _stream(run: Run, seconds: float, sp) -> None:
    end = run.ap.t_s + seconds
    while run.ap.t_s < end:
        run.ap.offboard_setpoint(**sp(run.ap.t_s))
        run.step()


def test_offboard_setpoints_are_used_as_sent():
    ap, run = _airborne()
    ap.offboard_setpoint(pos_ned_m=(0.0, 0.0, -5.0))
    ap.set_mode(6, 0)
    _stream(run, 15.0, lambda t: {"pos_ned_m": (3.0, 4.0, -6.0)})
    np.testing.assert_allclose(ap.true_pos_ned_m, [3.0, 4.0, -6.0], atol=0.1)
    # velocity only: drag (1/s) is taken out by the velocity integrator, slowly (tau ~7 s)
    _stream(run, 3.0, lambda t: {"vel_ned_m_s": (1.0, 0.0, 0.0)})
    assert 0.5 < ap.vel_ned_m_s[0] < 0.95
    _stream(run, 20.0, lambda t: {"vel_ned_m_s": (1.0, 0.0, 0.0)})
    assert ap.vel_ned_m_s[0] == pytest.approx(1.0, abs=0.05)
    # an infeasible jump shows as lag (the setpoint is not smoothed)
    n0 = ap.true_pos_ned_m[0]
    _stream(run, 1.0, lambda t: {"pos_ned_m": (n0 + 20.0, 4.0, -6.0)})
    assert ap.true_pos_ned_m[0] < n0 + 10.0


@pytest.mark.parametrize(
    ("action", "mode"),
    # 0 (position mode) needs RC: without it real PX4 SITL returns home (measured, px4 tier)
    [(0, PX4Mode.AUTO_RTL), (5, PX4Mode.AUTO_LOITER), (4, PX4Mode.AUTO_LAND),
     (3, PX4Mode.AUTO_RTL)],
)
def test_offboard_stream_loss_triggers_failsafe(action, mode):
    ap, run = _airborne({"COM_OBL_RC_ACT": action, "COM_OF_LOSS_T": 0.5})
    ap.offboard_setpoint(pos_ned_m=(0.0, 0.0, -5.0))
    ap.set_mode(6, 0)
    _stream(run, 2.0, lambda t: {"pos_ned_m": (0.0, 0.0, -5.0)})
    t_last = ap.t_s
    assert run.until(lambda a: a.mode != PX4Mode.OFFBOARD, 5.0)
    assert ap.t_s - t_last == pytest.approx(0.5, abs=0.05)
    assert ap.mode == mode
    assert run.kinds("failsafe")


def test_data_link_loss_failsafe_uses_nav_dll_act():
    ap, run = _airborne({"NAV_DLL_ACT": 2, "COM_DL_LOSS_T": 5})
    ap.gcs_heartbeat()
    t_hb = ap.t_s
    assert run.until(lambda a: a.mode == PX4Mode.AUTO_RTL, 10.0)
    assert ap.t_s - t_hb == pytest.approx(5.0, abs=0.05)
    assert "Data link lost" in run.texts()
    ap.gcs_heartbeat()
    run.step()
    assert "Data link regained" in run.texts()


def test_data_link_loss_disabled_by_default():
    ap, run = _airborne()
    ap.gcs_heartbeat()
    run.for_(15.0)
    assert ap.mode == PX4Mode.AUTO_LOITER and "Data link lost" in run.texts()
    assert not run.kinds("failsafe")


def test_low_battery_warns_then_critical_lands():
    ap, run = _airborne({"COM_LOW_BAT_ACT": 2})
    ap.inject_battery(0.14)
    run.step()
    assert any("Battery low" in t for t in run.texts()) and ap.mode == PX4Mode.AUTO_LOITER
    ap.inject_battery(0.06)
    run.step()
    assert ap.mode == PX4Mode.AUTO_LAND
    assert run.until(lambda a: not a.in_air, 30.0)


def test_battery_drains_while_flying_and_blocks_arming_when_critical():
    ap, run = _airborne()
    before = ap.battery_remaining_frac
    run.for_(60.0)
    assert before - ap.battery_remaining_frac == pytest.approx(60.0 / 1200.0, rel=0.05)
    ground = make_ap()
    ground.inject_battery(0.05)
    assert ground.arm(True) == 1
    assert ground.arm(True, force=True) == 0


def test_geofence_breach_triggers_gf_action():
    ap, run = _airborne({"GF_ACTION": 3, "RTL_RETURN_ALT": 8.0})
    lat, lon = HOME[0], HOME[1]
    fence = [
        SimMissionItem(
            0,
            FRAME_GLOBAL_RELATIVE_ALT_INT,
            NAV_FENCE_CIRCLE_INCLUSION,
            0,
            1,
            15.0,
            0,
            0,
            0,
            round(lat * 1e7),
            round(lon * 1e7),
            0.0,
            1,
        )
    ]
    assert ap.set_items(1, fence) == 0
    from sim_harness.geodesy import ned2geodetic

    tlat, tlon, talt = ned2geodetic(40.0, 0.0, -5.0, *HOME)
    ap.reposition(tlat, tlon, talt)
    assert run.until(lambda a: a.mode == PX4Mode.AUTO_RTL, 30.0)
    assert 14.5 < ap.true_pos_ned_m[0] < 17.0
    assert "Geofence breached" in run.texts()


def test_max_horizontal_distance_fence():
    ap, run = _airborne({"GF_MAX_HOR_DIST": 10.0})
    from sim_harness.geodesy import ned2geodetic

    tlat, tlon, talt = ned2geodetic(0.0, 30.0, -5.0, *HOME)
    ap.reposition(tlat, tlon, talt, speed_m_s=2.0)
    run.for_(25.0)
    assert ap.mode == PX4Mode.AUTO_LOITER and run.kinds("failsafe")
    assert 10.0 < ap.true_pos_ned_m[1] < 16.0


def test_gps_loss_denies_arming_and_lands_in_air():
    ground = make_ap()
    ground.inject_gps_loss(True)
    assert ground.arm(True) == 1 and ground.gps_fix_type == 0 and not ground.sensors_healthy
    ap, run = _airborne()
    ap.inject_gps_loss(True)
    run.step()
    assert ap.mode == PX4Mode.AUTO_LAND
    assert run.until(lambda a: not a.in_air, 30.0)


def test_wind_is_rejected_in_hold():
    ap, run = _airborne(wind_ned_m_s=(0.0, 4.0, 0.0))
    run.for_(20.0)
    np.testing.assert_allclose(ap.true_pos_ned_m, [0.0, 0.0, -5.0], atol=0.1)
    assert abs(ap.roll_rad) > math.radians(10)  # leaning into the wind


def test_gps_noise_moves_the_estimate_not_the_truth_seeded():
    a, _run_a = _airborne(gps_noise_m=0.5, rng=np.random.default_rng(5))
    b, _run_b = _airborne(gps_noise_m=0.5, rng=np.random.default_rng(5))
    assert np.array_equal(a.pos_ned_m, b.pos_ned_m)
    assert np.linalg.norm(a.pos_ned_m - a.true_pos_ned_m) > 0.0


def test_parameters_typed_and_range_checked():
    ap = make_ap()
    p = ap.params
    assert p.get("NAV_ACC_RAD") == 2.0 and p.type_of("NAV_DLL_ACT") == 6
    assert p.type_of("MPC_XY_CRUISE") == 9
    assert p.set("MPC_XY_CRUISE", 7.5) and p.get("MPC_XY_CRUISE") == 7.5
    assert not p.set("MPC_XY_CRUISE", -1.0) and not p.set("NOPE", 1.0)
    assert p.names() == sorted(p.names()) and "MIS_TAKEOFF_ALT" in p.names()
    with pytest.raises(SimConfigError, match="NOPE"):
        make_ap({"NOPE": 1.0})
    with pytest.raises(SimConfigError, match="dynamics"):
        make_ap(dynamics="bogus")


def test_mission_start_needs_a_mission():
    ap = make_ap()
    assert ap.start_mission(0) == 2
    ap.set_items(0, mission([(5, 0, 5)]))
    assert ap.start_mission(3) == 2 and ap.start_mission(0) == 0
    assert ap.mode == PX4Mode.AUTO_MISSION and not ap.armed


def test_wind_gust_pushes_the_vehicle_off_a_leg_until_the_integrator_catches_up():
    ap, run = _airborne()
    from sim_harness.geodesy import ned2geodetic

    tlat, tlon, talt = ned2geodetic(60.0, 0.0, -5.0, *HOME)
    ap.reposition(tlat, tlon, talt, speed_m_s=2.0)
    run.for_(5.0)
    ap.inject_wind((0.0, 8.0, 0.0))
    start = len(run.t)
    run.for_(25.0)
    east = run.positions[start:, 1]
    assert east.max() > 0.3  # blown sideways ...
    assert abs(ap.true_pos_ned_m[1]) < 0.1  # ... and back on the line later
