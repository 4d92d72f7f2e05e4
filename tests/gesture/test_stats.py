"""Confidence intervals of the held-out figures, checked against closed forms."""

import math

import pytest

from gesture.stats import proportion_ci, rate_ci


@pytest.mark.parametrize("n", [1, 10, 313])
def test_no_error_at_all_has_the_closed_form_lower_bound(n):
    # Clopper-Pearson with k = n: lower = (alpha/2)^(1/n), upper = 1
    lo, hi = proportion_ci(n, n)
    assert lo == pytest.approx(0.025 ** (1 / n), rel=1e-9) and hi == 1.0
    lo, hi = proportion_ci(0, n)
    assert lo == 0.0 and hi == pytest.approx(1 - 0.025 ** (1 / n), rel=1e-9)


def test_313_rows_cannot_show_99_75_percent():
    assert proportion_ci(313, 313)[0] < 0.9975


def test_interval_holds_the_estimate_and_narrows_with_n():
    lo1, hi1 = proportion_ci(95, 100)
    lo2, hi2 = proportion_ci(950, 1000)
    assert lo1 < 0.95 < hi1 and lo2 < 0.95 < hi2
    assert hi2 - lo2 < hi1 - lo1


def test_rate_interval_of_no_event_is_minus_log_alpha():
    # Poisson, 0 events: upper = -ln(alpha/2) / exposure
    lo, hi = rate_ci(0, 4.0)
    assert lo == 0.0 and hi == pytest.approx(-math.log(0.025) / 4.0, rel=1e-9)


def test_rate_interval_of_one_event_matches_the_poisson_tails():
    lo, hi = rate_ci(1, 1.0)
    # P(X >= 1 | lo) = 0.025 and P(X <= 1 | hi) = 0.025
    assert 1 - math.exp(-lo) == pytest.approx(0.025, rel=1e-6)
    assert math.exp(-hi) * (1 + hi) == pytest.approx(0.025, rel=1e-6)


def test_bad_counts_are_refused_and_empty_is_none():
    assert proportion_ci(0, 0) is None and rate_ci(0, 0.0) is None
    with pytest.raises(ValueError):
        proportion_ci(5, 4)
    with pytest.raises(ValueError):
        rate_ci(-1, 1.0)
