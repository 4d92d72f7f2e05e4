"""The simulator must fly the recorded PX4 SITL square flights like PX4 did - not kinder.

Each recorded flight's setup (waypoints, parameters, speed; for offboard the setpoint profile of
the README) is flown through the Autopilot in virtual time with RTK-level estimate noise and
measured exactly as /work/shared/data/px4_sitl/README.md defines the errors. Bands:

- mean and max error within [0.9, 1.4] x PX4's (issue 19: never kinder than 0.9 x PX4) and the
  stroke time within +-15 %;
- the sim's flown path within 10 cm (mean) of PX4's flown path and vice versa;
- plus the absolute facts of DESIGN.md: dense defaults at least 2x slower than planned with a
  max error of at least 0.5 m; tuned corners at most 15 cm mean; position-only offboard lags at
  least 0.5 m; pos+vel+acc+drag offboard about 5 cm mean (3.5..7 cm).
"""

from __future__ import annotations

import numpy as np
import pytest

from tests.sim_harness import fidelity as fid

TUNED = {"MPC_Z_V_AUTO_UP": 1.0, "MPC_Z_V_AUTO_DN": 1.0, "NAV_MC_ALT_RAD": 0.2}
SQ = fid.square_ned()

FLIGHTS = {
    "rtk_M_dense_a0.3_v1": lambda: fid.fly_mission(
        fid.densify(SQ, 0.25), speed_m_s=1.0, accept_m=0.3
    ),
    "rtk_M_sparse1_a0.3_v1": lambda: fid.fly_mission(
        fid.densify(SQ, 1.0), speed_m_s=1.0, accept_m=0.3
    ),
    "rtk_M_sparse1_a0.3_v1_zv1_altrad0.2": lambda: fid.fly_mission(
        fid.densify(SQ, 1.0), speed_m_s=1.0, accept_m=0.3, params=TUNED
    ),
    "rtk_M_corners_a0.3_v1_zv1_altrad0.2": lambda: fid.fly_mission(
        SQ, speed_m_s=1.0, accept_m=0.3, params=TUNED
    ),
    "rtk_O_const_pos_v1": lambda: fid.fly_offboard(SQ, 1.0, profile="const", ff="pos"),
    "rtk_O_smooth_posvelacc_drag1_v1": lambda: fid.fly_offboard(
        SQ, 1.0, profile="smooth", ff="posvelacc", drag_ff=1.0
    ),
}

_cache: dict[str, fid.StrokeResult] = {}


def _sim(name: str) -> fid.StrokeResult:
    if name not in _cache:
        _cache[name] = FLIGHTS[name]()
    return _cache[name]


@pytest.mark.parametrize("name", sorted(FLIGHTS))
def test_errors_and_time_match_px4(shared_data, name):
    rec = fid.measure_recorded(fid.load_recorded(shared_data / "px4_sitl", name))
    sim = _sim(name)
    assert 0.9 * rec.mean_err_m <= sim.mean_err_m <= 1.4 * rec.mean_err_m, (
        name,
        sim.mean_err_m,
        rec.mean_err_m,
    )
    assert 0.9 * rec.max_err_m <= sim.max_err_m <= 1.4 * rec.max_err_m, (
        name,
        sim.max_err_m,
        rec.max_err_m,
    )
    assert abs(sim.stroke_time_s - rec.stroke_time_s) <= 0.15 * rec.stroke_time_s, (
        name,
        sim.stroke_time_s,
        rec.stroke_time_s,
    )


@pytest.mark.parametrize("name", sorted(FLIGHTS))
def test_flown_path_matches_px4_trace(shared_data, name):
    rec = fid.load_recorded(shared_data / "px4_sitl", name)
    sim = _sim(name)
    m = (rec.t_s >= rec.t0_s) & (rec.t_s <= rec.t1_s)
    ms = sim.t_s <= sim.t_s[0] + sim.stroke_time_s
    px4_to_sim, _ = fid.trace_distance(rec.pos_ned_m[m], sim.pos_ned_m[ms])
    sim_to_px4, _ = fid.trace_distance(sim.pos_ned_m[ms], rec.pos_ned_m[m])
    assert px4_to_sim <= 0.10 and sim_to_px4 <= 0.10, (name, px4_to_sim, sim_to_px4)


def test_dense_defaults_are_slow_and_loose():
    sim = _sim("rtk_M_dense_a0.3_v1")
    assert sim.time_ratio >= 2.0
    assert sim.max_err_m >= 0.5
    # the worst error is the overshoot above the top of the fast vertical climb
    top = -SQ[:, 2].min()
    assert -sim.pos_ned_m[:, 2].min() >= top + 1.0


def test_tuned_corners_are_precise():
    sim = _sim("rtk_M_corners_a0.3_v1_zv1_altrad0.2")
    assert sim.mean_err_m <= 0.15


def test_offboard_position_only_lags(shared_data):
    rec = fid.load_recorded(shared_data / "px4_sitl", "rtk_O_const_pos_v1")
    sim = _sim("rtk_O_const_pos_v1")
    assert sim.lag_m >= 0.5
    assert sim.lag_m == pytest.approx(fid.recorded_offboard_lag(rec), rel=0.2)


def test_offboard_feedforward_with_drag_is_about_5cm():
    sim = _sim("rtk_O_smooth_posvelacc_drag1_v1")
    assert 0.035 <= sim.mean_err_m <= 0.07


def test_offboard_feedforward_without_drag_term_is_worse():
    with_drag = _sim("rtk_O_smooth_posvelacc_drag1_v1")
    no_drag = fid.fly_offboard(SQ, 1.0, profile="smooth", ff="posvelacc", drag_ff=0.0)
    assert no_drag.mean_err_m > with_drag.mean_err_m


def test_measurement_reproduces_readme_figures(shared_data):
    """Our error computation on the recorded CSVs gives the README's table (cm)."""
    readme = {
        "rtk_M_dense_a0.3_v1": (12, 193),
        "rtk_M_corners_a0.3_v1_zv1_altrad0.2": (9, 21),
        "rtk_O_const_pos_v1": (13, 31),
    }
    for name, (mean_cm, max_cm) in readme.items():
        rec = fid.measure_recorded(fid.load_recorded(shared_data / "px4_sitl", name))
        assert rec.mean_err_m * 100 == pytest.approx(mean_cm, abs=1.0)
        assert rec.max_err_m * 100 == pytest.approx(max_cm, abs=1.5)


def test_flights_are_deterministic():
    a = fid.fly_mission(SQ, speed_m_s=1.0, accept_m=0.3, params=TUNED, seed=3)
    b = fid.fly_mission(SQ, speed_m_s=1.0, accept_m=0.3, params=TUNED, seed=3)
    np.testing.assert_array_equal(a.pos_ned_m, b.pos_ned_m)


JSBSIM_FLIGHTS = {
    "rtk_M_dense_a0.3_v1": lambda: fid.fly_mission(
        fid.densify(SQ, 0.25), speed_m_s=1.0, accept_m=0.3, dynamics="jsbsim"
    ),
    "rtk_O_smooth_posvelacc_drag1_v1": lambda: fid.fly_offboard(
        SQ, 1.0, profile="smooth", ff="posvelacc", drag_ff=1.0, dynamics="jsbsim"
    ),
}


@pytest.mark.parametrize("name", sorted(JSBSIM_FLIGHTS))
def test_jsbsim_backend_matches_px4_too(shared_data, name):
    rec = fid.measure_recorded(fid.load_recorded(shared_data / "px4_sitl", name))
    sim = JSBSIM_FLIGHTS[name]()
    assert 0.9 * rec.mean_err_m <= sim.mean_err_m <= 1.4 * rec.mean_err_m
    assert 0.9 * rec.max_err_m <= sim.max_err_m <= 1.4 * rec.max_err_m
    assert abs(sim.stroke_time_s - rec.stroke_time_s) <= 0.15 * rec.stroke_time_s
