import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mission.errors import PlanError
from mission.resample import resample_equidistant
from mission.timing import discrete_kinematics, time_path


def _kin(p, t):
    u, a = discrete_kinematics(t, p)
    return np.linalg.norm(u, axis=1), np.linalg.norm(a, axis=1)


def test_straight_line_trapezoid():
    p, _ = resample_equidistant(np.array([[0.0, 0, 0], [10.0, 0, 0]]), 0.05)
    t = time_path(p, 1.0, 0.5)
    speed, acc = _kin(p, t)
    assert speed.max() <= 1.0 + 1e-9 and acc.max() <= 0.5 + 1e-9
    # 10 m at 1 m/s with 0.5 m/s² ramps: L/v + v/a = 12 s (discretization: a few ms)
    assert t[-1] == pytest.approx(12.0, abs=0.05)
    assert np.all(np.diff(t) > 0)


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), v=st.floats(0.2, 3), a=st.floats(0.3, 4))
def test_random_paths_respect_speed_and_acceleration(seed, v, a):
    rng = np.random.default_rng(seed)
    pts = np.cumsum(rng.normal(0, 1, (8, 3)), axis=0)
    p, _ = resample_equidistant(pts, 0.05)
    t = time_path(p, v, a)
    speed, acc = _kin(p, t)
    assert speed.max() <= v * (1 + 1e-9)
    assert acc.max() <= a * (1 + 1e-3)
    assert np.all(np.diff(t) > 0)


def test_curvature_slows_down():
    def circle(r):
        th = np.linspace(0, 2 * np.pi, 2000)
        p, _ = resample_equidistant(np.column_stack([r * np.cos(th), r * np.sin(th),
                                                     0 * th]), 0.02)
        t = time_path(p, 2.0, 1.0)
        return p, t
    p, t = circle(0.5)
    speed, _ = _kin(p, t)
    mid = speed[len(speed) // 3: 2 * len(speed) // 3]
    assert mid.max() == pytest.approx(np.sqrt(0.8 * 1.0 * 0.5), rel=0.05)  # v = sqrt(0.8 a r)
    p, t = circle(10.0)
    speed, _ = _kin(p, t)
    assert speed.max() == pytest.approx(2.0, rel=1e-6)


def test_bad_inputs():
    with pytest.raises(PlanError):
        time_path(np.zeros((1, 3)), 1.0, 1.0)
    with pytest.raises(PlanError):
        time_path(np.array([[0.0, 0, 0], [0, 0, 0], [1, 0, 0]]), 1.0, 1.0)
    with pytest.raises(PlanError):
        time_path(np.array([[0.0, 0, 0], [1, 0, 0]]), 0.0, 1.0)
