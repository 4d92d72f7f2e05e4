"""Faults real PX4 handles itself: the offboard setpoint stream stopping mid-stroke.

`dronepaint fly --mode offboard` is killed (SIGKILL: no goodbye, the stream just stops) while the
vehicle paints. What this PX4 does is read from its own heartbeats (mode), status texts and SIH
ground truth. Measured (PX4 main 2026-03, defaults COM_OF_LOSS_T 1 s, COM_OBL_RC_ACT 0 =
"Position mode", no RC): "Failsafe activated" 1.0 s after the last setpoint, then AUTO.RTL —
the RC-less fallback of the position-mode action (cf. PX4 issue #20519) — "RTL: start return at
the current altitude", flying straight home across the formation. For a show that is unsafe: a
ground station whose stream dies (every vehicle at once when it is the ground station that
died) must leave the vehicles holding where they are or descending in place: `fly` sets
COM_OBL_RC_ACT 5 (Hold) and COM_OF_LOSS_T 0.5 s before it streams (and restores them after a
flight that ends normally; a killed fly leaves them set).

How far the vehicle may then move is PX4's physics and parameters, not a number picked here
(`drift_bound_m`, derived from PX4's code and the values read back from PX4 after the kill):
1. until the loss is declared (COM_OF_LOSS_T, plus one commander cycle `DETECT_S`) PX4 keeps
   tracking the last setpoint, whose velocity feed-forward keeps the vehicle going at about
   the speed v it had: v · (COM_OF_LOSS_T + DETECT_S);
2. Hold then loiters at PX4's braking point (navigator `calculate_breaking_stop`:
   `computeBrakingDistanceFromVelocity(v, MPC_JERK_AUTO, MPC_ACC_HOR, 0.6 · MPC_JERK_AUTO)` =
   v · (v / (2 · MPC_ACC_HOR) + 0.6 s)) ahead of where it is, and flies there.
At 1 m/s with 0.5 s and MPC_ACC_HOR 3 that is 1.37 m (the earlier test's 1 m bound was below
what PX4 can do at all). Measured: "Failsafe activated" 0.55 s after the last setpoint, then
AUTO.LOITER; 1.19 m from 1.07 m/s (bound 1.48 m). `MEASURE_M` allows for the truth's
resolution (1e-7° ≈ 1.1 cm) and the hold's own settling.
"""

from __future__ import annotations

import signal
import subprocess
import time

import numpy as np
import pytest

from tests.px4 import helpers as h

pytestmark = [pytest.mark.px4, pytest.mark.timeout(300)]
WATCH_AFTER_S = 10.0
SAFE_MODES = {"AUTO.LOITER", "AUTO.LAND"}   # stays in place / descends in place
DETECT_S = 0.1          # one commander / navigator cycle after the timeout
BRAKE_DELAY_S = 0.6     # PX4's braking-point delay: accel_delay_max / jerk = 0.6 j / j
MEASURE_M = 0.1


def drift_bound_m(speed_m_s: float, loss_timeout_s: float, acc_hor_m_s2: float) -> float:
    """The farthest PX4 can move after the stream stops (module doc), metres."""
    v = speed_m_s
    return v * (loss_timeout_s + DETECT_S) + v * (v / (2.0 * acc_hor_m_s2) + BRAKE_DELAY_S)


@pytest.fixture(scope="module")
def plan_dir(tmp_path_factory):
    return h.plan_square(tmp_path_factory.mktemp("plan") / "plan")


def test_offboard_stream_stopping_px4_fails_safe(px4_rig, plan_dir, tmp_path):
    (w,) = px4_rig.start(1, plan_dir=plan_dir, params=h.PX4_LIGHT_PARAMS)
    params = {n: w.peer.param_get(n) for n in ("COM_OF_LOSS_T", "COM_OBL_RC_ACT",
                                                "COM_RC_IN_MODE", "NAV_RCL_ACT")}
    proc = subprocess.Popen([str(h.DRONEPAINT), *h.fly_args(plan_dir, px4_rig.instances,
                                                              tmp_path / "log", "--mode",
                                                              "offboard")],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        lit = h.wait_until(lambda: any(v == 2000 for _, v in w.peer.servo_changes(
            h.LIGHT_OUTPUT)), 150.0)
        if lit:
            time.sleep(2.0)  # two seconds into the stroke: the vehicle is moving in OFFBOARD
    finally:
        t_kill = time.time()
        proc.send_signal(signal.SIGKILL)
        proc.wait(10)
    h.wait_until(lambda: w.truth.samples[-1][0] > t_kill + WATCH_AFTER_S, WATCH_AFTER_S + 5)
    in_force = {n: w.peer.param_get(n) for n in ("COM_OF_LOSS_T", "COM_OBL_RC_ACT",
                                                  "MPC_ACC_HOR", "MPC_JERK_AUTO")}
    changes = w.peer.mode_changes()
    before = [m for m in changes if m.t_wall_s <= t_kill]
    modes = [(round(m.t_wall_s - t_kill, 2), m.mode, m.armed) for m in changes
             if m.t_wall_s > t_kill]
    texts = [(round(t - t_kill, 2), txt) for t, _, txt in w.peer.texts if t > t_kill - 1]
    t_b, p_b = h.truth_enu(w.truth.between(t_kill - 0.5, t_kill), h.ORIGIN)
    speed = float(np.linalg.norm(np.diff(p_b[:, :2], axis=0).sum(axis=0))
                  / max(t_b[-1] - t_b[0], 1e-3)) if len(t_b) > 2 else float("nan")
    v_up = float((p_b[-1, 2] - p_b[0, 2]) / max(t_b[-1] - t_b[0], 1e-3)) if len(t_b) > 2 else 0.0
    _, p = h.truth_enu(w.truth.between(t_kill, t_kill + WATCH_AFTER_S), h.ORIGIN)
    drift_h = float(np.linalg.norm(p[:, :2] - p[0, :2], axis=1).max())
    climb = float((p[:, 2] - p[0, 2]).max())
    left = [t for t, mode, _ in modes if t > 0 and mode != "OFFBOARD"]
    loss_t, acc = in_force["COM_OF_LOSS_T"][0], in_force["MPC_ACC_HOR"][0]
    bound = drift_bound_m(speed, loss_t, acc)
    climb_bound = drift_bound_m(max(v_up, 0.0), loss_t, acc)
    h.write_artifact("px4_tier.json", "offboard_stream_stop", {
        "params_before_fly": {k: v and v[0] for k, v in params.items()},
        "params_in_force": {k: v and v[0] for k, v in in_force.items()}, "lit_before_stop": lit,
        "mode_before_stop": before and before[-1].mode,
        "modes_after_stop": modes, "status_texts": texts[:12],
        "left_offboard_after_s": left and left[0], "speed_at_stop_m_s": round(speed, 3),
        "horizontal_drift_m": round(drift_h, 3), "drift_bound_m": round(bound, 3),
        "climb_m": round(climb, 3), "climb_bound_m": round(climb_bound, 3)})
    assert lit, "the stroke never started (light never on in PX4's outputs)"
    assert before and before[-1].mode == "OFFBOARD", before[-1:]
    assert in_force["COM_OBL_RC_ACT"][0] == 5 and loss_t == pytest.approx(0.5), in_force
    # HEARTBEATs come at 1 Hz: the mode change is seen up to a second after PX4 made it
    assert left and left[0] <= loss_t + DETECT_S + 1.0, modes
    after = {mode for t, mode, _ in modes if t > 0}
    assert after <= SAFE_MODES, f"offboard stream lost: PX4 went {sorted(after)}"
    assert drift_h <= bound + MEASURE_M, (drift_h, bound, speed)
    assert climb <= climb_bound + MEASURE_M, (climb, climb_bound, v_up)
