"""`dronepaint fly` follow-ups: offboard drag default, honest planned time, separation re-check."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from gcs_plugin.cli.main import build_parser
from gcs_plugin.flight import FlyOptions, transit_schedule


def test_drag_feed_forward_defaults_to_one_on_cli_and_options():
    args = build_parser().parse_args(["fly", "plans", "--ports", "15000"])
    assert args.drag == 1.0
    assert FlyOptions().drag_coeff == 1.0
    assert build_parser().parse_args(["fly", "p", "--ports", "1", "--drag", "0"]).drag == 0.0


def test_transit_schedule_carries_the_drag_feed_forward():
    start, first = (0.0, 0.0, 5.0), (4.0, 0.0, 5.0)
    with_drag = transit_schedule(start, first, FlyOptions(drag_coeff=1.0))
    plain = transit_schedule(start, first, dataclasses.replace(FlyOptions(), drag_coeff=0.0))
    np.testing.assert_allclose(with_drag.pos_enu_m, plain.pos_enu_m)
    np.testing.assert_allclose(with_drag.vel_enu_m_s, plain.vel_enu_m_s)
    extra = with_drag.acc_enu_m_s2 - plain.acc_enu_m_s2
    # acc += drag * velocity 0.25 s ahead (mission.setpoints' lead): ~1 m/s^2 east at cruise
    cruise = np.abs(plain.vel_enu_m_s[:, 0] - 1.0) < 1e-6
    assert cruise.sum() > 10
    # (the lead sees the braking 0.25 s early: less at the cruise's end)
    assert np.median(extra[cruise, 0]) == pytest.approx(1.0, abs=1e-6)
    assert extra[:, 0].min() >= -1e-9
    assert np.abs(extra[:, 1:]).max() < 1e-9
    assert plain.pos_enu_m[0] == pytest.approx(start) and plain.pos_enu_m[-1] == pytest.approx(
        first)

