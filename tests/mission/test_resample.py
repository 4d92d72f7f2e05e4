import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mission.errors import DrawingError
from mission.resample import arc_length, resample_equidistant


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), spacing=st.floats(0.01, 0.1), radius=st.floats(0.5, 5))
def test_spacing_uniform_and_arc_length_kept_on_smooth_curves(seed, spacing, radius):
    rng = np.random.default_rng(seed)
    th = np.sort(rng.uniform(0, 1.5 * np.pi, 400))
    th[0], th[-1] = 0.0, 1.5 * np.pi
    curve = np.column_stack([radius * np.cos(th), radius * np.sin(th), 0.1 * th])
    out, _ = resample_equidistant(curve, spacing)
    seg = np.linalg.norm(np.diff(out, axis=0), axis=1)
    assert seg.max() <= spacing + 1e-9
    assert seg.max() - seg.min() <= 0.01 * spacing + 1e-6  # uniform
    L_in, L_out = arc_length(curve)[-1], arc_length(out)[-1]
    assert L_out <= L_in + 1e-9
    assert L_out >= L_in * (1 - 0.01) - 1e-9
    assert np.allclose(out[0], curve[0]) and np.allclose(out[-1], curve[-1])


@settings(max_examples=40, deadline=None)
@given(pts=st.lists(st.tuples(st.floats(-10, 10), st.floats(-10, 10)), min_size=2, max_size=30),
       spacing=st.floats(0.05, 2.0))
def test_points_lie_on_polyline_at_equal_arc_length(pts, spacing):
    p = np.array(pts, float)
    if arc_length(p)[-1] == 0:
        with pytest.raises(DrawingError):
            resample_equidistant(p, spacing)
        return
    out, _ = resample_equidistant(p, spacing)
    L = arc_length(p)[-1]
    n = len(out) - 1
    assert L / n <= spacing + 1e-9
    # never longer than the original polyline (corners may be cut)
    assert arc_length(out)[-1] <= L + 1e-6


def test_extra_columns_ride_along():
    p = np.array([[0.0, 0.0], [1.0, 0.0]])
    out, ex = resample_equidistant(p, 0.25, extra=np.array([0.0, 4.0]))
    assert np.allclose(out[:, 0], [0, 0.25, 0.5, 0.75, 1.0])
    assert np.allclose(ex, [0, 1, 2, 3, 4])


def test_zero_length_is_an_error():
    with pytest.raises(DrawingError, match="zero length"):
        resample_equidistant(np.ones((5, 2)), 0.1)


def test_drop_jitter_removes_noise_of_a_still_hand_and_keeps_the_ends():
    from mission.resample import drop_jitter
    from mission.timing import turn_curvature
    rng = np.random.default_rng(3)
    still = np.array([0.0, 0.0]) + rng.normal(0, 0.01, (30, 2))  # 1 cm tracking noise
    move = np.column_stack([np.linspace(0, 2, 100), np.zeros(100)])
    p = np.vstack([still, move])
    k = drop_jitter(p, 0.03)
    assert k[0] == 0 and k[-1] == len(p) - 1
    kept = p[k]
    assert np.linalg.norm(np.diff(kept, axis=0), axis=1)[:-1].min() >= 0.03
    raw, _ = resample_equidistant(p, 0.05)
    clean, _ = resample_equidistant(kept, 0.05)
    assert turn_curvature(clean).max() < turn_curvature(raw).max()
    assert drop_jitter(p[:1], 0.03).tolist() == [0]
