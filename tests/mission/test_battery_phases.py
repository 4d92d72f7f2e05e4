"""The live loop's flight-time estimates (`mission.safety.hover_flight_time_s`,
`painting_flight_time_s`) and their use with `check_battery`."""

from __future__ import annotations

import pytest

from mission.config import SafetyLimits
from mission.errors import SafetyError
from mission.safety import check_battery, hover_flight_time_s, painting_flight_time_s

LIMITS = SafetyLimits(endurance_s=100.0, battery_reserve_frac=0.25, climb_speed_m_s=1.5,
                      descent_speed_m_s=0.5)


def test_hover_flight_is_climb_plus_descent():
    ph = hover_flight_time_s(6.0, LIMITS)
    assert ph["takeoff"] == pytest.approx(4.0) and ph["end"] == pytest.approx(12.0)
    assert ph["total"] == pytest.approx(16.0) and ph["end_action"] == "land"
    assert ph["transit"] == ph["painting"] == 0.0
    assert hover_flight_time_s(-1.0, LIMITS)["total"] == 0.0


def test_painting_flight_is_transit_trajectory_and_landing_from_the_top():
    ph = painting_flight_time_s(20.0, (0.0, 0.0, 5.0), (3.0, 4.0, 5.0), 8.0, 2.0, LIMITS)
    assert ph["transit"] == pytest.approx(2.5)      # 5 m at 2 m/s
    assert ph["painting"] == pytest.approx(20.0)
    assert ph["end"] == pytest.approx(16.0)         # 8 m down at 0.5 m/s
    assert ph["takeoff"] == 0.0 and ph["total"] == pytest.approx(38.5)
    with pytest.raises(SafetyError, match="speed must be > 0"):
        painting_flight_time_s(1.0, (0, 0, 0), (1, 0, 0), 1.0, 0.0, LIMITS)


def test_painting_fits_or_not_by_charge():
    ph = painting_flight_time_s(20.0, (0.0, 0.0, 5.0), (3.0, 4.0, 5.0), 8.0, 2.0, LIMITS)
    assert check_battery(1, ph, LIMITS, 0.70)["limit"] == pytest.approx(45.0)
    with pytest.raises(SafetyError, match=r"vehicle 1: .*takes 38 s.*60% charge.*leaves 35 s"):
        check_battery(1, ph, LIMITS, 0.60)
