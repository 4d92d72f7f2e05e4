"""The rest-to-rest offboard schedule is flyable: what is streamed obeys the limits it states.

Checked on the streamed positions themselves (finite differences, `timing.discrete_kinematics`),
not on the schedule's own vel/acc fields: hand-drawn paths with centimetre kinks used to give
5–10 m/s² between setpoints while the acc field said ≤ 1.1 m/s².
"""

import itertools
from pathlib import Path

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from mission.config import PlanConfig
from mission.files import read_drawing
from mission.model import Trajectory
from mission.pipeline import trajectories_for_drawing
from mission.resample import resample_equidistant
from mission.setpoints import SMOOTH_TOL_M, offboard_setpoints
from mission.timing import discrete_kinematics, time_path
from tests.mission.helpers import ORIGIN

EXAMPLE = Path(__file__).resolve().parents[2] / "mission" / "examples" / "square_circle.json"
#: streamed finite-difference acceleration may exceed max_acc_m_s2 by at most this factor
ACC_FACTOR = 1.5


def _distance_to_polyline(q: np.ndarray, poly: np.ndarray) -> np.ndarray:
    out = np.full(len(q), np.inf)
    for a, b in itertools.pairwise(poly):
        d = b - a
        dd = float(d @ d)
        if dd == 0:
            continue
        u = np.clip((q - a) @ d / dd, 0.0, 1.0)
        out = np.minimum(out, np.linalg.norm(q - (a + u[:, None] * d), axis=1))
    return out


def _assert_feasible(traj: Trajectory, a_max: float, rate_hz: float) -> None:
    s = offboard_setpoints(traj, rate_hz=rate_hz, profile="rest_to_rest", max_acc_m_s2=a_max)
    u_traj, _ = discrete_kinematics(traj.t_s, traj.pos_enu_m)
    v_top = float(np.linalg.norm(u_traj, axis=1).max())
    u, acc = discrete_kinematics(s.t_s, s.pos_enu_m)
    fd_acc = np.linalg.norm(acc, axis=1)
    assert fd_acc.max() <= ACC_FACTOR * a_max, (fd_acc.max(), s.t_s[fd_acc.argmax()])
    assert np.linalg.norm(u, axis=1).max() <= v_top * (1 + 1e-6)
    assert np.linalg.norm(s.vel_enu_m_s, axis=1).max() <= v_top * (1 + 1e-6)
    # on the path: every setpoint within the stated smoothing deviation of the polyline …
    assert _distance_to_polyline(s.pos_enu_m, traj.pos_enu_m).max() <= SMOOTH_TOL_M + 1e-9
    # … and the path covered: every sample near a setpoint (deviation + half a stream step)
    near = [np.linalg.norm(s.pos_enu_m - p, axis=1).min() for p in traj.pos_enu_m]
    assert max(near) <= SMOOTH_TOL_M + 0.5 * v_top / rate_hz + 1e-6
    assert np.allclose(s.pos_enu_m[0], traj.pos_enu_m[0])
    assert np.allclose(s.pos_enu_m[-1], traj.pos_enu_m[-1])


@st.composite
def noisy_strokes(draw):
    """A few-waypoint path (bends and all), sampled every 5 cm, with ±1 cm jitter on each
    sample (the depth/tremor noise of a hand in front of a webcam), timed by the pipeline."""
    n = draw(st.integers(2, 5))
    seed = draw(st.integers(0, 2**31 - 1))
    rng = np.random.default_rng(seed)
    way = np.cumsum(rng.uniform(-1.0, 1.0, (n, 3)), axis=0) + np.array([0.0, 10.0, 10.0])
    p, _ = resample_equidistant(way, 0.05)
    p = p + rng.uniform(-0.01, 0.01, p.shape) * draw(st.sampled_from([0.0, 0.5, 1.0]))
    speed = draw(st.sampled_from([0.3, 0.6, 1.0]))
    t = time_path(p, speed, 1.5)
    return Trajectory(t_s=t, pos_enu_m=p, light_on=np.ones(len(t), bool))


@settings(max_examples=25, deadline=None)
@given(noisy_strokes(), st.sampled_from([1.0, 2.0]), st.sampled_from([20.0, 50.0]))
def test_noisy_strokes_stream_feasible_setpoints(traj, a_max, rate_hz):
    _assert_feasible(traj, a_max, rate_hz)


def test_example_drawing_streams_feasible_setpoints():
    trajs = trajectories_for_drawing(read_drawing(EXAMPLE), PlanConfig(origin=ORIGIN))
    assert trajs
    for traj in trajs:
        for a_max in (1.0, 2.0):
            _assert_feasible(traj, a_max, 20.0)


def test_straight_side_is_not_smoothed_or_slowed():
    p, _ = resample_equidistant(np.array([[0.0, 10, 8], [6.0, 10, 8]]), 0.05)
    traj = Trajectory(t_s=time_path(p, 1.0, 1.5), pos_enu_m=p, light_on=np.ones(len(p), bool))
    s = offboard_setpoints(traj, rate_hz=50, max_acc_m_s2=2.0)
    assert abs(s.t_s[-1] - (6 + np.pi / 4)) < 1e-6
    assert np.abs(s.pos_enu_m[:, 1:] - [10, 8]).max() < 1e-12
