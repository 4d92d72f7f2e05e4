"""mission.lagged_separation: separation for every timing within a lag of the model."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mission.errors import SeparationError
from mission.lagged_separation import check_lagged_separation, resample_path


def _line(p0, p1, t0, t1):
    return np.array([t0, t1], float), np.array([p0, p1], float)


def test_crossing_paths_are_safe_only_when_their_times_stay_apart():
    a = _line((-5, 0, 5), (5, 0, 5), 0, 10)          # through the origin at t = 5
    b = _line((0, -5, 5), (0, 5, 5), 20, 30)         # through it at t = 25
    assert check_lagged_separation([a, b], 1.5, lag_s=5.0).min_separation_m > 1.5
    with pytest.raises(SeparationError, match=r"vehicles 1 and 2 .* drifts by up to 25 s"):
        check_lagged_separation([a, b], 1.5, lag_s=25.0)
    rep = check_lagged_separation([a, b], 1.5, lag_s=math.inf, raise_on_violation=False)
    assert rep.min_separation_m == pytest.approx(0.0, abs=0.11)   # the swept paths cross


def test_parallel_paths_report_their_gap_conservatively():
    a = _line((0, 0, 5), (10, 0, 5), 0, 10)
    b = _line((0, 2, 5), (10, 2, 5), 3, 13)
    rep = check_lagged_separation([a, b], 2.5, lag_s=math.inf, vehicle_ids=[7, 9],
                                  raise_on_violation=False)
    assert 2.0 - 0.1 - 1e-9 <= rep.min_separation_m <= 2.0
    assert rep.worst_pair == (7, 9)
    # beyond the search radius (limit + spacing) nothing is reported: inf, i.e. "clear"
    assert check_lagged_separation([a, b], 1.5, lag_s=math.inf).min_separation_m == math.inf


def test_resampling_keeps_vertices_and_spacing():
    t, p = resample_path(np.array([0.0, 1.0, 3.0]), np.array([[0, 0, 0], [1, 0, 0], [1, 2, 0]]),
                         0.3)
    assert p[0].tolist() == [0, 0, 0] and p[-1].tolist() == [1, 2, 0]
    assert np.max(np.linalg.norm(np.diff(p, axis=0), axis=1)) <= 0.3 + 1e-9
    assert np.all(np.diff(t) >= 0)


_pt = st.tuples(*(st.floats(-5, 5) for _ in range(3)))


@settings(max_examples=40, deadline=None)
@given(st.lists(_pt, min_size=2, max_size=5), st.lists(_pt, min_size=2, max_size=5),
       st.floats(0, 20), st.floats(0, 30))
def test_never_above_the_true_minimum(pa, pb, shift_s, lag_s):
    """Conservative: the reported minimum is at most the distance of any two points of the paths
    whose times are within the lag (brute force over both paths sampled every 10 ms)."""
    a = (np.arange(len(pa), dtype=float) * 2.0, np.array(pa, float))
    b = (np.arange(len(pb), dtype=float) * 2.0 + shift_s, np.array(pb, float))
    rep = check_lagged_separation([a, b], 50.0, lag_s, raise_on_violation=False)

    def at(path, t):
        return np.column_stack([np.interp(t, path[0], path[1][:, k]) for k in range(3)])

    ta = np.arange(a[0][0], a[0][-1] + 1e-9, 0.01)
    tb = np.arange(b[0][0], b[0][-1] + 1e-9, 0.01)
    ok = np.abs(ta[:, None] - tb[None, :]) <= lag_s
    if ok.any():
        d = np.linalg.norm(at(a, ta)[:, None, :] - at(b, tb)[None, :, :], axis=2)
        assert rep.min_separation_m <= float(d[ok].min()) + 1e-9
