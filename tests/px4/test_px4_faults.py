"""Faults real PX4 handles itself: the offboard setpoint stream stopping mid-stroke.

`dronepaint fly --mode offboard` is killed (SIGKILL: no goodbye, the stream just stops) while the
vehicle paints. What this PX4 does is read from its own heartbeats (mode), status texts and SIH
ground truth. Measured (PX4 main 2026-03, defaults COM_OF_LOSS_T 1 s, COM_OBL_RC_ACT 0 =
"Position mode", no RC): "Failsafe activated" 1.0 s after the last setpoint, then AUTO.RTL —
the RC-less fallback of the position-mode action (cf. PX4 issue #20519) — "RTL: start return at
the current altitude", flying straight home across the formation. For a show that is unsafe: a
ground station whose stream dies (every vehicle at once when it is the ground station that
died) must leave the vehicles holding where they are or descending in place. The test asks for
that (AUTO.LOITER or AUTO.LAND, < 1 m horizontal drift in 10 s): `fly` has to configure PX4's
offboard-loss action (COM_OBL_RC_ACT 5 = Hold, or 4 = Land) before it streams.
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


@pytest.fixture(scope="module")
def plan_dir(tmp_path_factory):
    return h.plan_square(tmp_path_factory.mktemp("plan") / "plan")


@pytest.mark.xfail(strict=False, reason=(
    "issue 20, open: fly now sets COM_OBL_RC_ACT 5 / COM_OF_LOSS_T 0.5 and PX4 holds instead of "
    "returning home across the formation (measured: AUTO.LOITER), but it still drifts 1.3-1.4 m "
    "from 1 m/s before it stops, above this test's 1 m bound"))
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
    changes = w.peer.mode_changes()
    before = [m for m in changes if m.t_wall_s <= t_kill]
    modes = [(round(m.t_wall_s - t_kill, 2), m.mode, m.armed) for m in changes
             if m.t_wall_s > t_kill]
    texts = [(round(t - t_kill, 2), txt) for t, _, txt in w.peer.texts if t > t_kill - 1]
    _, p = h.truth_enu(w.truth.between(t_kill, t_kill + WATCH_AFTER_S), h.ORIGIN)
    drift_h = float(np.linalg.norm(p[:, :2] - p[0, :2], axis=1).max())
    climb = float((p[:, 2] - p[0, 2]).max())
    left = [t for t, mode, _ in modes if t > 0 and mode != "OFFBOARD"]
    h.write_artifact("px4_tier.json", "offboard_stream_stop", {
        "params": {k: v and v[0] for k, v in params.items()}, "lit_before_stop": lit,
        "mode_before_stop": before and before[-1].mode,
        "modes_after_stop": modes, "status_texts": texts[:12],
        "left_offboard_after_s": left and left[0], "horizontal_drift_m": round(drift_h, 3),
        "climb_m": round(climb, 3)})
    assert lit, "the stroke never started (light never on in PX4's outputs)"
    assert before and before[-1].mode == "OFFBOARD", before[-1:]
    assert left and left[0] <= params["COM_OF_LOSS_T"][0] + 2.0, modes
    after = {mode for t, mode, _ in modes if t > 0}
    assert after <= SAFE_MODES and drift_h < 1.0 and climb < 0.5, (
        f"offboard stream lost: PX4 went {sorted(after)}, drift {drift_h:.2f} m, climb "
        f"{climb:.2f} m with COM_OBL_RC_ACT {params['COM_OBL_RC_ACT']}; fly should set PX4's "
        "offboard-loss action to Hold (5) or Land (4) before streaming")
