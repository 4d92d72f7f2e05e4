import numpy as np
import pytest

from mission.config import LightConfig, PlanConfig
from mission.geo import enu_to_geodetic, to_e7
from mission.items import (
    DO_CHANGE_SPEED,
    DO_SET_ACTUATOR,
    DO_SET_SERVO,
    NAV_LAND,
    NAV_RETURN_TO_LAUNCH,
    NAV_TAKEOFF,
    NAV_WAYPOINT,
    light_of_item,
    mission_items,
)
from mission.model import Trajectory
from mission.waypoints import choose_waypoints
from tests.mission.helpers import ORIGIN, SQUARE_ENU, timed


def _two_strokes():
    a = timed(SQUARE_ENU[:2])
    b = timed(np.array([[3, 10, 8], [3, 10, 14]]), light=False)
    c = timed(SQUARE_ENU[2:4], speed=0.5)
    t = np.concatenate([a.t_s, b.t_s[1:] + a.t_s[-1], c.t_s[1:] + a.t_s[-1] + b.t_s[-1]])
    p = np.concatenate([a.pos_enu_m, b.pos_enu_m[1:], c.pos_enu_m[1:]])
    lo = np.concatenate([a.light_on, b.light_on[1:], c.light_on[1:]])
    return Trajectory(t, p, lo)


def _items(cfg, traj=None):
    traj = traj or _two_strokes()
    wp = choose_waypoints(traj, cfg.acceptance_radius_m, cfg.max_deviation_m)
    return wp, mission_items(wp, traj.color_rgb[wp.index[1:]], cfg, cfg.home_point)


def test_item_sequence_takeoff_speed_light_land():
    cfg = PlanConfig(origin=ORIGIN)
    wp, items = _items(cfg)
    cmds = [it.command for it in items]
    assert [it.seq for it in items] == list(range(len(items)))
    assert items[0].current and not any(it.current for it in items[1:])
    assert cmds[0] == NAV_TAKEOFF and cmds[-1] == NAV_LAND
    assert cmds.count(NAV_WAYPOINT) == len(wp) == 4
    assert not any(it.command == DO_SET_SERVO for it in items)   # PX4 rejects 183 in missions
    act = [it for it in items if it.command == DO_SET_ACTUATOR]
    assert [it.param1 for it in act] == [1.0, -1.0, 1.0, -1.0]   # actuator set 1: on / off
    assert all(np.isnan([it.param2, it.param3, it.param4]).all() for it in act)  # unchanged
    assert [light_of_item(it, cfg.light) for it in act] == [True, False, True, False]
    speeds = [it.param2 for it in items if it.command == DO_CHANGE_SPEED]
    assert speeds == [1.0, 0.5]  # pen-up/first leg at 1, the slow third stroke at 0.5
    for it in items:
        if it.command == NAV_WAYPOINT:
            assert it.param2 == 0.3 and it.param4 == 180.0 and it.frame == 5
        if it.command == DO_CHANGE_SPEED:
            assert it.param1 == 1.0 and it.frame == 2
    # AMSL altitudes and exact lat/lon of the waypoints
    lat, lon, alt = enu_to_geodetic(wp.pos_enu_m, ORIGIN)
    navs = [it for it in items if it.command == NAV_WAYPOINT]
    assert [it.x for it in navs] == to_e7(lat).tolist()
    assert [it.y for it in navs] == to_e7(lon).tolist()
    assert np.allclose([it.z for it in navs], alt)
    assert items[0].z == pytest.approx(alt[0])


def test_relative_frame_rtl_hold_and_rgb_servos():
    cfg = PlanConfig(origin=ORIGIN, altitude_frame=6, end_action="rtl", takeoff=False,
                     light=LightConfig(command="servo", output=5, rgb_sets=(6, 7, 8)))
    wp, items = _items(cfg)
    assert items[0].command == DO_CHANGE_SPEED
    assert items[-1].command == NAV_RETURN_TO_LAUNCH
    navs = [it for it in items if it.command == NAV_WAYPOINT]
    assert all(it.frame == 6 for it in navs)
    assert np.allclose([it.z for it in navs], wp.pos_enu_m[:, 2], atol=1e-3)  # home = origin
    on = [it for it in items if it.command == DO_SET_SERVO][:4]
    assert [(it.param1, it.param2) for it in on] == [(5, 1900), (6, 1900), (7, 1900), (8, 1900)]
    assert [light_of_item(it, cfg.light) for it in on] == [True, None, None, None]
    hold = _items(PlanConfig(origin=ORIGIN, end_action="hold"))[1]
    assert hold[-1].command == DO_SET_ACTUATOR and hold[-1].param1 == -1.0


def test_actuator_rgb_sets_and_bad_light_configs():
    from mission.errors import PlanError

    light = LightConfig(rgb_sets=(2, 3, 4))
    cfg = PlanConfig(origin=ORIGIN, light=light)
    first = next(it for it in _items(cfg)[1] if it.command == DO_SET_ACTUATOR)
    assert first.param1 == 1.0 and -1.0 <= first.param2 <= 1.0   # colour 0..255 -> -1..+1
    assert light.px4_output_function == 301
    for bad in ({"command": "relay"}, {"output": 0}, {"actuator_set": 7},
                {"rgb_sets": (2, 3, 9)}, {"pwm_on_us": 1000}):
        with pytest.raises(PlanError):
            LightConfig(**bad)
    assert LightConfig.from_json(light.to_json()) == light
