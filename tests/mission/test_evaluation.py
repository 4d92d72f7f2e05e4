"""The paper's Table-1 metrics: distances to a reference curve, summaries and the 95 % CI."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from mission.evaluation import (
    EvaluationError,
    fit_target,
    mean_ci95,
    path_errors,
    summarize,
    target_polyline,
)
from tests.geometry_oracle import distance_to_polyline


def test_known_distances_to_a_square():
    sq = target_polyline("square", (0, 0), 2.0)
    pts = np.array([[0.0, 0.0], [1.0, 0.0], [1.5, 0.0], [2.0, 2.0], [0.0, -1.0]])
    np.testing.assert_allclose(distance_to_polyline(pts, sq),
                               [1.0, 0.0, 0.5, np.sqrt(2), 0.0], atol=1e-12)


def test_circle_offset_path_has_constant_error():
    c = target_polyline("circle", (1, 2), 2.0, points_per_side=500)
    a = np.linspace(0, 2 * np.pi, 200)
    pts = np.stack([1 + 1.05 * np.cos(a), 2 + 1.05 * np.sin(a)], axis=1)
    e = path_errors(pts, c, t_s=np.linspace(0, 4, 200))
    assert e.mean_m == pytest.approx(0.05, abs=2e-4)
    assert e.max_m == pytest.approx(0.05, abs=2e-4)
    assert e.rmse_m == pytest.approx(0.05, abs=2e-4)
    assert e.time_s == pytest.approx(4.0)
    assert e.as_cm()["mean_cm"] == pytest.approx(5.0, abs=0.02)


def test_triangle_is_equilateral_and_closed():
    t = target_polyline("triangle", (0, 0), 3.0)
    np.testing.assert_allclose(t[0], t[-1])
    corners = t[[0, 100, 200]]
    sides = np.linalg.norm(corners - np.roll(corners, 1, axis=0), axis=1)
    np.testing.assert_allclose(sides, 3.0)
    np.testing.assert_allclose((t.max(0) + t.min(0)) / 2, 0.0, atol=1e-12)


def test_ci_matches_scipy_t_interval():
    v = [0.05, 0.061, 0.043, 0.07, 0.052]
    lo, hi = mean_ci95(v)
    ref = stats.t.interval(0.95, len(v) - 1, loc=np.mean(v), scale=stats.sem(v))
    assert (lo, hi) == pytest.approx(ref)
    assert mean_ci95([0.05]) is None


def test_summarize_means_over_trials():
    sq = target_polyline("square", (0, 0), 2.0)
    trials = [path_errors(np.array([[1.0 + d, 0.0], [1.0 + d, 0.5]]), sq, np.array([0.0, t]))
              for d, t in ((0.01, 2.0), (0.03, 4.0))]
    s = summarize("square", trials)
    assert s.mean_m == pytest.approx(0.02) and s.time_s == pytest.approx(3.0)
    assert s.trials == 2 and s.mean_ci95_m[0] < 0.02 < s.mean_ci95_m[1]
    assert s.as_cm()["mean_cm"] == pytest.approx(2.0)


def test_fit_target_recovers_centre_and_size():
    rng = np.random.default_rng(0)
    tri = target_polyline("triangle", (0.3, -0.2), 1.7)
    pts = tri[::3] + rng.normal(0, 0.005, size=tri[::3].shape)
    c, size = fit_target(pts, "triangle")
    np.testing.assert_allclose(c, [0.3, -0.2], atol=0.01)
    assert size == pytest.approx(1.7, abs=0.02)


@pytest.mark.parametrize("call, match", [
    (lambda: target_polyline("star"), "unknown target shape 'star'"),
    (lambda: target_polyline("circle", size=0), "size must be > 0"),
    (lambda: path_errors(np.zeros((0, 2)), np.zeros((2, 2))), "at least 1"),
    (lambda: path_errors(np.array([[np.nan, 0]]), np.zeros((2, 2))), "NaN/inf at point 0"),
    (lambda: path_errors(np.zeros((1, 3)), np.zeros((2, 2))), "3-D but the reference"),
    (lambda: path_errors(np.zeros((2, 2)), np.zeros((2, 2)), np.zeros(3)), "t_s must be 2"),
    (lambda: summarize("square", []), "no trials"),
])
def test_bad_input(call, match):
    with pytest.raises(EvaluationError, match=match):
        call()
