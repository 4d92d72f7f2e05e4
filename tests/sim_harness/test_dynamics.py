"""Dynamics backends: point mass and JSBSim (the project's quadrotor model)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim_harness.autopilot import PX4Mode
from sim_harness.dynamics import make_dynamics
from sim_harness.dynamics.jsbsim_backend import LBF_PER_N, JSBSimQuad
from sim_harness.dynamics.pointmass import G_M_S2, PointMass
from tests.sim_harness import fidelity as fid
from tests.sim_harness.autopilot_helpers import Run, make_ap

HOVER = (0.0, 0.0, -G_M_S2)


def _run(dyn, seconds, thrust, yaw=0.0, motors=True, dt=0.01):
    for _ in range(round(seconds / dt)):
        dyn.step(dt, thrust, yaw, motors)


def test_pointmass_rests_on_ground_without_thrust_and_hovers_with_g():
    pm = PointMass()
    _run(pm, 2.0, (0.0, 0.0, 0.0), motors=False)
    assert pm.on_ground and pm.pd == 0.0
    pm.place(0.0, 0.0, -10.0)
    _run(pm, 5.0, HOVER)
    assert pm.pd == pytest.approx(-10.0, abs=1e-9) and pm.vd == pytest.approx(0.0, abs=1e-9)


def test_pointmass_linear_drag_sets_terminal_speed_and_wind_carries_it():
    pm = PointMass(drag_per_s=1.0)
    pm.place(0.0, 0.0, -10.0)
    _run(pm, 10.0, (2.0, 0.0, -G_M_S2))  # 2 m/s^2 north against 1/s drag -> 2 m/s
    assert pm.vn == pytest.approx(2.0, abs=1e-3)
    assert pm.pitch < -math.radians(5)  # nose down to accelerate north
    pm.set_wind((0.0, 3.0, 0.0))
    _run(pm, 10.0, HOVER)
    assert pm.ve == pytest.approx(3.0, abs=1e-3) and pm.vn == pytest.approx(0.0, abs=1e-3)


def test_pointmass_thrust_lag():
    pm = PointMass(tilt_tau_s=0.1)
    pm.place(0.0, 0.0, -10.0)
    _run(pm, 1.0, HOVER)
    pm.step(0.1, (5.0, 0.0, -G_M_S2), 0.0, True)
    # after one time constant the thrust reached ~63 % of the command
    assert pm._tn == pytest.approx(5.0 * (1 - math.exp(-1)), rel=1e-6)


def test_make_dynamics_rejects_unknown():
    with pytest.raises(ValueError, match="unknown dynamics"):
        make_dynamics("rocket")


def test_jsbsim_frame_signs():
    """Rotor thrust lifts; more thrust in front pitches the nose up; more thrust on the right
    rolls left; drag_n pushes north (LOCAL frame)."""
    q = JSBSimQuad()
    f = q._fdm
    w = G_M_S2 / 4.0 * LBF_PER_N

    def hold(per_rotor: dict[str, float], seconds: float, extra=None):
        for _ in range(round(seconds / 0.004)):
            for name, value in per_rotor.items():
                f[f"external_reactions/rotor_{name}/magnitude"] = value
            for name, value in (extra or {}).items():
                f[f"external_reactions/{name}/magnitude"] = value
            f.run()
        q._read_state()

    hold({r: 1.5 * w for r in ("fr", "rl", "fl", "rr")}, 1.0)
    assert q.vd < -1.0 and not q.on_ground  # climbing
    hold({r: w for r in ("fr", "rl", "fl", "rr")}, 0.5, {"drag_n": 0.5 * LBF_PER_N})
    assert q.vn > 0.1  # pushed north
    base = q.pitch
    hold({"fr": 1.01 * w, "fl": 1.01 * w, "rr": 0.99 * w, "rl": 0.99 * w}, 0.3, {"drag_n": 0.0})
    assert q.pitch > base + 0.01  # nose up
    q2 = JSBSimQuad()
    f = q2._fdm
    q = q2
    hold({r: 1.5 * w for r in ("fr", "rl", "fl", "rr")}, 0.5)
    hold({"fr": 1.01 * w, "rr": 1.01 * w, "fl": 0.99 * w, "rl": 0.99 * w}, 0.3)
    assert q2.roll < -0.01  # right side up -> roll left


def test_jsbsim_vehicle_hovers_stably():
    ap = make_ap(dynamics="jsbsim")
    assert ap.arm(True) == 0 and ap.takeoff(5.0) == 0
    run = Run(ap)
    assert run.until(lambda a: a.mode == PX4Mode.AUTO_LOITER, 20.0)
    run.for_(8.0)
    start = len(run.t)
    run.for_(10.0)
    pos = run.positions[start:]
    assert np.max(np.abs(pos - [0.0, 0.0, -5.0])) < 0.03
    assert abs(ap.roll_rad) < 0.01 and abs(ap.pitch_rad) < 0.01
    assert np.max(np.linalg.norm(run.velocities[start:], axis=1)) < 0.05


def test_jsbsim_lands_and_disarms():
    ap = make_ap(dynamics="jsbsim")
    ap.arm(True)
    ap.takeoff(3.0)
    run = Run(ap)
    run.until(lambda a: a.mode == PX4Mode.AUTO_LOITER, 20.0)
    ap.land()
    assert run.until(lambda a: not a.armed, 30.0)
    assert abs(ap.true_pos_ned_m[2]) < 0.05


def test_both_backends_fly_the_same_mission_alike():
    tuned = {"MPC_Z_V_AUTO_UP": 1.0, "MPC_Z_V_AUTO_DN": 1.0, "NAV_MC_ALT_RAD": 0.2}
    sq = fid.square_ned()
    pm = fid.fly_mission(sq, speed_m_s=1.0, accept_m=0.3, params=tuned, dynamics="pointmass")
    js = fid.fly_mission(sq, speed_m_s=1.0, accept_m=0.3, params=tuned, dynamics="jsbsim")
    assert js.mean_err_m == pytest.approx(pm.mean_err_m, abs=0.04)
    assert js.stroke_time_s == pytest.approx(pm.stroke_time_s, rel=0.15)
    mean_gap, _ = fid.trace_distance(js.pos_ned_m, pm.pos_ned_m)
    assert mean_gap < 0.08


@pytest.mark.parametrize("dt", [0.01, 0.02, 0.05])
def test_jsbsim_clock_keeps_up_with_any_step(dt):
    """JSBSim runs fixed 4 ms frames; steps that are not a multiple must not lose time."""
    q = JSBSimQuad()
    t0 = q._fdm.get_sim_time()
    for _ in range(round(1.0 / dt)):
        q.step(dt, (0.0, 0.0, 0.0), 0.0, False)
    assert q._fdm.get_sim_time() - t0 == pytest.approx(1.0, abs=0.0041)
