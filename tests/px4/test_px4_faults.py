"""Faults real PX4 handles itself: the offboard setpoint stream stopping mid-stroke.

`dronepaint fly --mode offboard` is killed (SIGKILL: no goodbye, the stream just stops) while the
vehicle paints. What this PX4 does is read from its own heartbeats (mode), status texts and SIH
ground truth: with COM_OF_LOSS_T (1 s) and COM_OBL_RC_ACT (0 = position mode, which needs RC; no
RC here) it must leave OFFBOARD by itself and stay where it was (no fly-away), whatever PX4 issue
#20519 says about the RC-less fallback. The measured behaviour goes to tests/artifacts.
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
    modes = [(round(m.t_wall_s - t_kill, 2), m.mode, m.armed) for m in w.peer.mode_changes()
             if m.t_wall_s > t_kill - 3]
    texts = [(round(t - t_kill, 2), txt) for t, _, txt in w.peer.texts if t > t_kill - 1]
    _, p = h.truth_enu(w.truth.between(t_kill, t_kill + WATCH_AFTER_S), h.ORIGIN)
    drift_h = float(np.linalg.norm(p[:, :2] - p[0, :2], axis=1).max())
    climb = float((p[:, 2] - p[0, 2]).max())
    left = [t for t, mode, _ in modes if t > 0 and mode != "OFFBOARD"]
    h.write_artifact("px4_tier.json", "offboard_stream_stop", {
        "params": {k: v and v[0] for k, v in params.items()}, "lit_before_stop": lit,
        "modes_after_stop": modes, "status_texts": texts[:12],
        "left_offboard_after_s": left and left[0], "horizontal_drift_m": round(drift_h, 3),
        "climb_m": round(climb, 3)})
    assert lit, "the stroke never started (light never on in PX4's outputs)"
    assert any(mode == "OFFBOARD" for _, mode, _ in modes), modes
    assert left and left[0] <= params["COM_OF_LOSS_T"][0] + 2.0, modes
    assert drift_h < 1.0 and climb < 0.5, (drift_h, climb)
