"""The rest-to-rest offboard schedule is flyable: what is streamed obeys the limits it states.

Checked on the streamed positions themselves (finite differences, `timing.discrete_kinematics`),
not on the schedule's own vel/acc fields: hand-drawn paths with centimetre kinks used to give
5–10 m/s² between setpoints while the acc field said ≤ 1.1 m/s².

Why a finite difference may exceed a_max although the motion does not: the second difference
of samples of a smooth motion is a weighted average of its acceleration over the stencil, so it
is ≤ max |a| (no tolerance needed). The streamed positions are not on the smooth curve but on
its chords (the flown path is a polyline of vertices ≤ DENSE_SPACING_M apart): a chord of length
ds on a curve of curvature κ is off the curve by at most its sagitta δ = κ·ds²/8, and the three
positions of the stencil (steps h₀, h₁; weights of absolute sum 4/(h₀·h₁)) can add 4·δ/(h₀·h₁)
to the estimate. With the schedule's own bound v²·κ ≤ a_max, that is a_max·r²/2, r =
ds/(v·√(h₀·h₁)) (the vertex spacing over one stream step; v a lower bound of the speed within
the stencil). So every interior sample is
held to a_max·(1 + r²/2): 0.5 % above a_max at 1 m/s and 20 Hz; near rest (r ≫ 1) the
estimate says nothing. The schedule that allowed |a_tan + a_centripetal| = 1.2·a_max in its
ramps failed this on the example drawing and on ~7 % of the noisy strokes.
"""

from pathlib import Path

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from mission.config import PlanConfig
from mission.files import read_drawing
from mission.model import Trajectory
from mission.pipeline import trajectories_for_drawing
from mission.resample import resample_equidistant
from mission.setpoints import DENSE_SPACING_M, SMOOTH_TOL_M, offboard_setpoints
from mission.timing import discrete_kinematics, time_path
from tests.geometry_oracle import distance_to_polyline
from tests.mission.helpers import ORIGIN

EXAMPLE = Path(__file__).resolve().parents[2] / "mission" / "examples" / "square_circle.json"
#: float rounding of the finite differences (relative)
FD_RTOL = 1e-9


def _fd_acc_bound(t_s: np.ndarray, u: np.ndarray, a_max: float) -> np.ndarray:
    """(N,) bound on the finite-difference acceleration at each sample (module doc): a_max·(1 +
    r²/2), r = DENSE_SPACING_M / (v_lo·√(h₀·h₁)), v_lo = the slower adjacent step's mean speed
    less what a_max can change it by within a step (inf at the ends, reached from rest)."""
    h = np.diff(t_s)
    sp = np.linalg.norm(u, axis=1)
    v_adj = np.minimum(np.concatenate([[0.0], sp]), np.concatenate([sp, [0.0]]))
    h0, h1 = np.concatenate([h[:1], h]), np.concatenate([h, h[-1:]])
    v_lo = np.maximum(v_adj - a_max * np.maximum(h0, h1), 0.0)
    with np.errstate(divide="ignore"):
        r = DENSE_SPACING_M / (v_lo * np.sqrt(h0 * h1))
    return a_max * (1.0 + r**2 / 2) * (1 + FD_RTOL)


def _assert_feasible(traj: Trajectory, a_max: float, rate_hz: float) -> None:
    s = offboard_setpoints(traj, rate_hz=rate_hz, profile="rest_to_rest", max_acc_m_s2=a_max)
    u_traj, _ = discrete_kinematics(traj.t_s, traj.pos_enu_m)
    v_top = float(np.linalg.norm(u_traj, axis=1).max())
    u, acc = discrete_kinematics(s.t_s, s.pos_enu_m)
    excess = np.linalg.norm(acc, axis=1) / _fd_acc_bound(s.t_s, u, a_max)
    assert excess.max() <= 1.0, (excess.max(), s.t_s[excess.argmax()])
    assert np.linalg.norm(u, axis=1).max() <= v_top * (1 + 1e-6)
    assert np.linalg.norm(s.vel_enu_m_s, axis=1).max() <= v_top * (1 + 1e-6)
    # on the path: every setpoint within the stated smoothing deviation of the polyline …
    assert distance_to_polyline(s.pos_enu_m, traj.pos_enu_m).max() <= SMOOTH_TOL_M + 1e-9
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
