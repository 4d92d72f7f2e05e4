import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mission.crazyflie_trajectory import (
    MAX_POLY4D_PIECES,
    POLY4D_BYTES,
    LightEvent,
    chunk_pieces,
    fit_poly7,
    light_schedule,
    plan_crazyflie_trajectory,
)
from mission.errors import PlanError
from mission.model import Trajectory


def polyline_trajectory(corners, speed_m_s=0.5, dt_s=0.05, light=None):
    corners = np.asarray(corners, float)
    pts, lit = [corners[0]], [False]
    for i, (a, b) in enumerate(itertools.pairwise(corners)):
        n = max(round(np.linalg.norm(b - a) / (speed_m_s * dt_s)), 1)
        for k in range(1, n + 1):
            pts.append(a + (b - a) * k / n)
            lit.append(True if light is None else light[i])
    p = np.array(pts)
    return Trajectory(t_s=np.arange(len(p)) * dt_s, pos_enu_m=p, light_on=np.array(lit))


SQUARE = [[0, 0, 1], [1.5, 0, 1], [1.5, 0, 2.5], [0, 0, 2.5], [0, 0, 1]]


@pytest.mark.parametrize("speed", [0.5, 1.0])
def test_square_fit_within_one_centimetre(speed):
    traj = polyline_trajectory(SQUARE, speed)
    plan = plan_crazyflie_trajectory(traj)
    t = np.linspace(traj.t_s[0], traj.t_s[-1], 2000)
    ref = np.column_stack([np.interp(t, traj.t_s, traj.pos_enu_m[:, k]) for k in range(3)])
    err = np.linalg.norm(plan.position_m(t) - ref, axis=1)
    assert err.max() < 0.01
    assert plan.fit_error_max_m < 0.01
    assert plan.duration_s == pytest.approx(traj.duration_s)
    # every chunk fits its half of the 4 KB memory
    assert all(len(c.pieces) <= MAX_POLY4D_PIECES // 2 for c in plan.chunks)
    assert all(c.memory_bytes == POLY4D_BYTES * len(c.pieces) for c in plan.chunks)


def test_pieces_join_continuously_in_position_and_velocity():
    theta = np.linspace(0, 2 * np.pi, 200)
    p = np.column_stack([np.cos(theta), np.zeros_like(theta), 1.5 + np.sin(theta)])
    traj = Trajectory(t_s=np.linspace(0, 12, 200), pos_enu_m=p, light_on=np.ones(200, bool))
    poly, err_max, _ = fit_poly7(traj)
    assert err_max < 0.01
    for a, b in zip(poly.pieces[:-1], poly.pieces[1:], strict=False):
        T = a.duration_s
        end = a.coeffs[:3] @ (T ** np.arange(8))
        vel_end = a.coeffs[:3, 1:] @ (np.arange(1, 8) * T ** np.arange(7))
        np.testing.assert_allclose(end, b.coeffs[:3, 0], atol=1e-6)
        np.testing.assert_allclose(vel_end, b.coeffs[:3, 1], atol=1e-4)


def test_chunks_are_consecutive_and_bounded():
    traj = polyline_trajectory(SQUARE * 3, 1.0)
    poly, _, _ = fit_poly7(traj)
    chunks = chunk_pieces(poly, 7)
    assert sum(len(c.pieces) for c in chunks) == len(poly.pieces)
    for a, b in itertools.pairwise(chunks):
        assert b.t0_s == pytest.approx(a.t0_s + a.duration_s)
    with pytest.raises(PlanError):
        chunk_pieces(poly, 32)


def test_light_schedule_follows_pen():
    traj = polyline_trajectory(
        [[0, 0, 1], [1, 0, 1], [1, 0, 2], [2, 0, 2]], 1.0, light=[True, False, True]
    )
    events = light_schedule(traj)
    on_off = [e.color_rgb is not None for e in events]
    assert on_off == [True, False, True, False]
    assert events[0] == LightEvent(0.0, (255, 255, 255))
    assert events[1].t_s == pytest.approx(1.0)
    assert events[2].t_s == pytest.approx(2.0)
    assert events[-1].t_s == pytest.approx(traj.t_s[-1])


def test_bad_input_is_named():
    with pytest.raises(PlanError, match="increase"):
        fit_poly7(Trajectory(t_s=[0, 1, 1], pos_enu_m=np.zeros((3, 3)), light_on=[True] * 3))
    with pytest.raises(PlanError, match="at least 2"):
        fit_poly7(Trajectory(t_s=[0], pos_enu_m=np.zeros((1, 3)), light_on=[True]))


@settings(max_examples=30, deadline=None)
@given(
    corners=st.lists(
        st.tuples(st.floats(-1.5, 1.5), st.floats(0.5, 2.0)), min_size=2, max_size=6, unique=True
    ),
    speed=st.floats(0.3, 1.0),
)
def test_any_timed_polyline_fits_within_one_centimetre(corners, speed):
    from mission.timing import time_path

    c = np.array([[x, 0.0, z] for x, z in corners])
    if np.min(np.linalg.norm(np.diff(c, axis=0), axis=1)) < 0.1:
        return  # degenerate legs
    pts = [c[0]]
    for a, b in itertools.pairwise(c):
        n = max(int(np.ceil(np.linalg.norm(b - a) / 0.05)), 1)
        pts += [a + (b - a) * k / n for k in range(1, n + 1)]
    p = np.array(pts)
    traj = Trajectory(t_s=time_path(p, speed, 2.0), pos_enu_m=p, light_on=np.ones(len(p), bool))
    plan = plan_crazyflie_trajectory(traj)
    t = np.linspace(traj.t_s[0], traj.t_s[-1], 3000)
    ref = np.column_stack([np.interp(t, traj.t_s, p[:, k]) for k in range(3)])
    assert np.linalg.norm(plan.position_m(t) - ref, axis=1).max() < 0.01
    assert plan.duration_s == pytest.approx(traj.duration_s)
