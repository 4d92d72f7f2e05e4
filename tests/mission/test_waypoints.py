from itertools import pairwise

import numpy as np

from mission.waypoints import choose_waypoints, corner_indices
from tests.geometry_oracle import distance_to_polyline
from tests.mission.helpers import SQUARE_ENU, circle_enu, timed


def test_square_gets_only_its_corners():
    wp = choose_waypoints(timed(SQUARE_ENU), acceptance_radius_m=0.3, max_deviation_m=0.05)
    assert len(wp) == 5
    assert np.allclose(wp.pos_enu_m, SQUARE_ENU, atol=1e-9)
    assert wp.corner.all()
    assert wp.max_deviation_m < 1e-9
    assert np.allclose(wp.leg_speed_m_s, 1.0)
    assert wp.leg_light_on.all()


def test_circle_denser_but_never_closer_than_acceptance_radius():
    traj = timed(circle_enu(2.0), speed=1.0)
    for tol in (0.02, 0.05, 0.2):
        wp = choose_waypoints(traj, acceptance_radius_m=0.3, max_deviation_m=tol)
        gaps = np.linalg.norm(np.diff(wp.pos_enu_m, axis=0), axis=1)
        assert gaps.min() >= 0.3 - 1e-9
        assert wp.max_deviation_m <= max(tol, 0.3**2 / (8 * 2.0)) + 1e-9
        # each sample from the segment between the waypoints around it (measured independently)
        p, k = traj.pos_enu_m, wp.index
        dev = max(distance_to_polyline(p[i:j + 1], p[[i, j]]).max() for i, j in pairwise(k))
        assert np.isclose(dev, wp.max_deviation_m)
    few = choose_waypoints(traj, 0.3, 0.2)
    many = choose_waypoints(traj, 0.3, 0.02)
    assert len(many) > len(few) > 5


def test_pen_changes_and_holds_are_waypoints():
    a = timed(np.array([[0, 0, 5], [4, 0, 5]], float))
    b = timed(np.array([[4, 0, 5], [4, 0, 8]], float), light=False)
    c = timed(np.array([[4, 0, 8], [0, 0, 8]], float))
    t = np.concatenate([a.t_s, b.t_s[1:] + a.t_s[-1], [b.t_s[-1] + a.t_s[-1] + 2.0],
                        c.t_s[1:] + b.t_s[-1] + a.t_s[-1] + 2.0])
    p = np.concatenate([a.pos_enu_m, b.pos_enu_m[1:], b.pos_enu_m[-1:], c.pos_enu_m[1:]])
    lo = np.concatenate([a.light_on, b.light_on[1:], [False], c.light_on[1:]])
    from mission.model import Trajectory
    wp = choose_waypoints(Trajectory(t, p, lo))
    assert np.allclose(wp.pos_enu_m, [[0, 0, 5], [4, 0, 5], [4, 0, 8], [0, 0, 8]])
    assert wp.leg_light_on.tolist() == [True, False, True]
    assert np.allclose(wp.hold_s, [0, 0, 2.0, 0])


def test_corner_detection_finds_right_angles_only():
    p = timed(SQUARE_ENU).pos_enu_m
    c = corner_indices(p, 0.3, 30.0)
    assert len(c) == 3  # the interior corners; ends are handled separately
    assert np.allclose(p[c], SQUARE_ENU[1:4])
    line = timed(np.array([[0, 0, 0], [10, 0, 0.0]])).pos_enu_m
    assert corner_indices(line, 0.3, 30.0).size == 0
