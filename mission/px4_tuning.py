"""The PX4 parameters a painted stroke needs in mission mode (the link sets and restores them),
and the time PX4 will really take to fly the waypoints with them.

From the PX4 SITL measurements in DESIGN.md and the simulator calibrated against them
(bench/bench_fidelity.py; PX4 parameter ranges as in sim_harness/params.py / PX4's parameter
reference):

- DO_CHANGE_SPEED sets the horizontal speed only; vertical legs fly at MPC_Z_V_AUTO_UP/DN
  (defaults 3 / 1.5 m/s) and overshoot: both are set to the fastest lit leg's speed, clipped to
  [0.5, 3] m/s (the documented minimum is 0.5; 3 is PX4's own climb default).
- The vertical acceptance is NAV_MC_ALT_RAD (0.8 m default): 0.2 m for painting (range 0.05–5).
- MPC_XY_CRUISE is the speed used before the first DO_CHANGE_SPEED: the plan's fastest leg.
- MPC_XY_P (horizontal position gain, default 0.95, range 0–2) → 1.8. After every corner the
  cross-track error decays at this rate; with 0.95 it stays ~10 cm for seconds (sim at 1 m/s:
  10.0/21.4 cm → 5.1/12.8 cm with this and the two below). Only the outer position loop is
  changed: the velocity loop (MPC_XY_VEL_*_ACC) and the attitude loops — the airframe-specific
  tuning — are left alone, and 1.8 keeps a margin below the documented maximum of 2.
- MPC_ACC_HOR (default 3, range 2–15) → 4: below MPC_ACC_HOR_MAX's default 5, so it never
  asks more of the airframe than its own manual-mode limit.
- MPC_JERK_AUTO (default 4, range 1–80) → at least `base_jerk_m_s3` = 6: each stop at a corner
  costs ~√(v/j) s, so 4 → 6 brings the square at 1 m/s from 1.34× to 1.19× of length/speed.
  PX4 also caps the horizontal speed at a waypoint so that it could stop at the next one:
  v_max(d) = (−b + sqrt(b² + 8·a·d)) / 2 with b = 4a²/j, a = MPC_ACC_HOR, j = MPC_JERK_AUTO
  (0.16 m/s at 0.25 m, 0.62 at 1 m, 3.0 at 6 m with the defaults a = 3, j = 4 — the measured
  figures). For every leg that does not end at a forced stop (corner, pen change, end) the jerk
  needed to reach the leg's planned speed is j = 4a²v / (2ad − v²); MPC_JERK_AUTO is raised to
  the largest such value, up to `max_jerk_m_s3` = 8 (a conservative cap: no airframe should be
  made twice as jerky as PX4's default without a test flight). Legs that still cannot reach
  their speed are counted in `speed_capped_legs` (informational: PX4 flies them slower).
  Stiffer settings (velocity gain 4, jerk 20, acc 5) fly the sim a little tighter but change
  the airframe's velocity-loop tuning: not used.

`px4_stroke_time_s` is the honest planned time of a waypoint stroke, modelled on how PX4's
auto trajectory flies each run between forced waypoints (corners, pen changes, holds, ends):
a jerk-limited ramp from rest to the leg speed (PX4's VelocitySmoothing), cruise, then braking
along PX4's waypoint speed cap v_max(d) above (so braking is slower than the time-optimal
profile: the approach to a corner takes (V − v_r)/a + b/(2a)·ln(V/v_r) with v_r the cap at the
acceptance radius), until the acceptance radius (horizontal legs, param2) or NAV_MC_ALT_RAD
(vertical legs, at MPC_Z_V_AUTO_UP/DN and MPC_ACC_UP/DOWN_MAX) is reached; the axes of a
diagonal run are time-synchronized (the slower one counts). Waypoints inside a run (curves) are
passed no faster than PX4 could still stop at the next one and than the turn allows
(sqrt(MPC_XY_TRAJ_P·a·r·tan(α/2)), PX4's computeMaxSpeedInWaypoint), taken at each leg's
middle. On the simulator calibrated against PX4 SITL: the 6 m square within 4 % (legs within
~0.2 s: 7.2 s at 1 m/s, 5.4 s at 2 m/s), a horizontal 2 m circle within 6 %; a vertical circle
is over-estimated by up to 25 % at 1 m/s (PX4 cuts those waypoints' corners).
Use it for "time vs plan": length / speed ignores the stops (at 2 m/s on a 6 m square PX4
needs ~1.7× that, whatever the tuning).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping
from dataclasses import replace

import numpy as np

from mission.waypoints import WaypointPlan

PX4_DEFAULTS: dict[str, float] = {
    "MPC_Z_V_AUTO_UP": 3.0,
    "MPC_Z_V_AUTO_DN": 1.5,
    "NAV_MC_ALT_RAD": 0.8,
    "MPC_XY_CRUISE": 5.0,
    "MPC_ACC_HOR": 3.0,
    "MPC_JERK_AUTO": 4.0,
    "MPC_XY_P": 0.95,
    "MPC_ACC_UP_MAX": 4.0,
    "MPC_ACC_DOWN_MAX": 3.0,
}

#: painting values of the horizontal position gain and acceleration (see module doc)
PAINT_XY_P = 1.8
PAINT_ACC_HOR_M_S2 = 4.0
PAINT_JERK_M_S3 = 6.0


def px4_waypoint_speed_cap(distance_m: np.ndarray | float, acc_m_s2: float = 3.0,
                           jerk_m_s3: float = 4.0) -> np.ndarray:
    """PX4's horizontal speed cap at a waypoint `distance_m` before the next one (m/s)."""
    d = np.asarray(distance_m, dtype=float)
    b = 4.0 * acc_m_s2**2 / jerk_m_s3
    return 0.5 * (-b + np.sqrt(b * b + 8.0 * acc_m_s2 * d))


def px4_params_for(wp: WaypointPlan, alt_acceptance_m: float = 0.2,
                   max_jerk_m_s3: float = 8.0, base_jerk_m_s3: float = PAINT_JERK_M_S3,
                   xy_pos_gain: float = PAINT_XY_P,
                   acc_hor_m_s2: float = PAINT_ACC_HOR_M_S2) -> dict[str, float]:
    """The PX4 parameters to set before flying the waypoints `wp` in mission mode."""
    lit = wp.leg_speed_m_s[wp.leg_light_on] if wp.leg_light_on.any() else wp.leg_speed_m_s
    stroke_v = float(lit.max()) if lit.size else 1.0
    v_z = float(np.clip(stroke_v, 0.5, 3.0))
    params = {
        "MPC_Z_V_AUTO_UP": round(v_z, 3),
        "MPC_Z_V_AUTO_DN": round(v_z, 3),
        "NAV_MC_ALT_RAD": float(alt_acceptance_m),
        "MPC_XY_CRUISE": round(float(np.clip(wp.leg_speed_m_s.max(initial=stroke_v), 0.5, 20)),
                               3),
        "MPC_XY_P": float(np.clip(xy_pos_gain, 0.0, 2.0)),
        "MPC_ACC_HOR": float(np.clip(acc_hor_m_s2, 2.0, 5.0)),
    }
    a = params["MPC_ACC_HOR"]
    j_needed = max(PX4_DEFAULTS["MPC_JERK_AUTO"], base_jerk_m_s3)
    if len(wp) >= 3:
        d_h = np.linalg.norm(np.diff(wp.pos_enu_m[:, :2], axis=0), axis=1)
        v = wp.leg_speed_m_s
        flowing = ~wp.corner[1:]  # legs ending at a waypoint PX4 may pass without stopping
        den = 2 * a * d_h - v**2
        ok = flowing & (den > 0) & (v > 0)
        if ok.any():
            j_needed = max(j_needed, float((4 * a * a * v[ok] / den[ok]).max()))
    j = float(min(j_needed, max(max_jerk_m_s3, base_jerk_m_s3)))
    if j != PX4_DEFAULTS["MPC_JERK_AUTO"]:
        params["MPC_JERK_AUTO"] = round(j, 2)
    return params


def speed_capped_legs(wp: WaypointPlan, params: dict[str, float]) -> int:
    """How many flowing legs PX4 will still fly slower than planned with `params`."""
    if len(wp) < 3:
        return 0
    a = params.get("MPC_ACC_HOR", PX4_DEFAULTS["MPC_ACC_HOR"])
    j = params.get("MPC_JERK_AUTO", PX4_DEFAULTS["MPC_JERK_AUTO"])
    d_h = np.linalg.norm(np.diff(wp.pos_enu_m[:, :2], axis=0), axis=1)
    cap = px4_waypoint_speed_cap(d_h, a, j)
    flowing = ~wp.corner[1:] & (d_h > 0)
    return int((flowing & (cap < wp.leg_speed_m_s * 0.999)).sum())


def _ramp(v: float, acc: float, jerk: float) -> tuple[float, float]:
    """(time, distance) of a jerk-limited ramp from rest to `v` (symmetric S-curve)."""
    t = v / acc + acc / jerk if v * jerk >= acc * acc else 2.0 * math.sqrt(v / jerk)
    return t, 0.5 * v * t


def rest_to_rest_time_s(length_m: float, speed_m_s: float, acc_m_s2: float,
                        jerk_m_s3: float) -> float:
    """Shortest time to move `length_m` from rest to rest under speed, acceleration and jerk
    limits (PX4's VelocitySmoothing, one axis)."""
    if length_m <= 0.0 or speed_m_s <= 0.0:
        return 0.0
    t, d = _ramp(speed_m_s, acc_m_s2, jerk_m_s3)
    if 2.0 * d <= length_m:
        return 2.0 * t + (length_m - 2.0 * d) / speed_m_s
    lo, hi = 0.0, speed_m_s  # the peak speed a short run reaches: bisection on 2·d(v) = L
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if 2.0 * _ramp(mid, acc_m_s2, jerk_m_s3)[1] <= length_m else (lo, mid)
    return 2.0 * _ramp(lo, acc_m_s2, jerk_m_s3)[0] if lo > 0 else 0.0


def px4_run_time_s(length_m: float, speed_m_s: float, acc_m_s2: float, jerk_m_s3: float,
                   accept_m: float) -> float:
    """Time PX4's auto mode takes from rest to accepting a waypoint `length_m` away: S-curve
    ramp to `speed_m_s`, cruise, braking along the waypoint speed cap down to the acceptance
    radius `accept_m` (see module doc)."""
    if length_m <= accept_m or speed_m_s <= 0.0:
        return 0.0
    a, j = acc_m_s2, jerk_m_s3
    b = 4.0 * a * a / j
    v_r = float(px4_waypoint_speed_cap(accept_m, a, j))

    def brake(v: float) -> tuple[float, float]:  # (time, distance) from v down to v_r
        if v <= v_r:
            return 0.0, 0.0
        d_v = (v * v + b * v) / (2.0 * a)
        return (v - v_r) / a + b / (2.0 * a) * math.log(v / v_r), d_v - accept_m

    def run(v: float) -> tuple[float, float]:
        t_a, d_a = _ramp(v, a, j)
        t_b, d_b = brake(v)
        return t_a + t_b, d_a + d_b

    span = length_m - accept_m
    t, d = run(speed_m_s)
    if d <= span:
        return t + (span - d) / speed_m_s
    lo, hi = 0.0, speed_m_s  # too short to reach the speed: the peak speed it reaches
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if run(mid)[1] <= span else (lo, mid)
    return run(lo)[0] + (span - run(lo)[1]) / max(lo, 1e-6)


def px4_stroke_time_s(wp: WaypointPlan, params: dict[str, float] | None = None,
                      accept_radius_m: float = 0.3) -> float:
    """Time PX4 needs from the first to the last waypoint of `wp` with `params` set (see
    module doc); holds (param1) included. `params` default: `px4_params_for(wp)`;
    `accept_radius_m`: the items' param2."""
    if len(wp) < 2:
        return float(wp.hold_s.sum()) if len(wp) else 0.0
    p = dict(PX4_DEFAULTS, **(px4_params_for(wp) if params is None else params))
    j = p["MPC_JERK_AUTO"]
    stops = np.flatnonzero(wp.corner | (wp.hold_s > 0))
    stops = np.unique(np.concatenate([[0, len(wp) - 1], stops]))
    total = float(wp.hold_s.sum())
    a_h, alt_r = p["MPC_ACC_HOR"], p["NAV_MC_ALT_RAD"]
    turn_acc = p.get("MPC_XY_TRAJ_P", 0.5) * a_h
    for a, b in itertools.pairwise(stops.tolist()):
        pts = wp.pos_enu_m[a:b + 1]
        d = np.diff(pts, axis=0)
        h = np.linalg.norm(d[:, :2], axis=1)
        v_h = wp.leg_speed_m_s[a:b].astype(float).copy()
        # flowing waypoints: PX4 passes them no faster than it could stop at the one after,
        # and than the turn allows (computeMaxSpeedInWaypoint); along the leg the speed may
        # rise above that: take it at the leg's middle
        for k in range(len(h) - 1):
            u, w = pts[k, :2] - pts[k + 1, :2], pts[k + 2, :2] - pts[k + 1, :2]
            nu, nw = float(np.linalg.norm(u)), float(np.linalg.norm(w))
            alpha = (math.acos(float(np.clip(u @ w / (nu * nw), -1.0, 1.0)))
                     if nu > 1e-6 and nw > 1e-6 else math.pi)
            turn = math.sqrt(max(turn_acc * accept_radius_m * math.tan(min(alpha, 3.1) / 2),
                                 0.0))
            at_wp = min(float(px4_waypoint_speed_cap(h[k + 1], a_h, j)), turn)
            bb = 4.0 * a_h * a_h / j
            mid = 0.5 * (-bb + math.sqrt(bb * bb + 4.0 * a_h * h[k] + 4.0 * at_wp * at_wp))
            v_h[k] = min(v_h[k], max(mid, at_wp, 1e-3))
        v_z = np.where(d[:, 2] >= 0, p["MPC_Z_V_AUTO_UP"], p["MPC_Z_V_AUTO_DN"])
        legs_t = float(np.maximum(h / v_h, np.abs(d[:, 2]) / v_z).sum())
        big_h, big_z = float(h.sum()), float(np.abs(d[:, 2]).sum())
        vp = float(v_h.max())
        over_h = px4_run_time_s(big_h, vp, a_h, j, accept_radius_m) - (
            (big_h - accept_radius_m) / vp if big_h > accept_radius_m else 0.0)
        up = d[:, 2].sum() >= 0
        vz = p["MPC_Z_V_AUTO_UP"] if up else p["MPC_Z_V_AUTO_DN"]
        acc_z = p["MPC_ACC_UP_MAX"] if up else p["MPC_ACC_DOWN_MAX"]
        over_z = px4_run_time_s(big_z, vz, acc_z, j, alt_r) - (
            (big_z - alt_r) / vz if big_z > alt_r else 0.0)
        # the legs' own time counts the acceptance radius too: the overheads replace it
        legs_t -= min(accept_radius_m / vp, legs_t) if big_h >= big_z else min(alt_r / vz, legs_t)
        total += legs_t + max(over_h, over_z, 0.0)
    return total


def px4_waypoint_times_s(wp, params: Mapping[str, float] | None,
                         accept_radius_m: float) -> np.ndarray:
    """(K,) when PX4 is planned to have passed each waypoint of `wp`, from the first (s).

    At forced stops (first, corners, holds, last) this is `mission.px4_tuning.px4_stroke_time_s`
    of the waypoints up to there (its model sums runs between stops, so the prefix is exact
    in it; the hold at the stop is counted: MAVSDK's `current` moves on after it); waypoints
    flown through in between get that run's time shared by path length. The last entry is
    the whole stroke's time.
    """
    k = len(wp)
    if k == 0:
        return np.zeros(0)
    stops = np.unique(np.concatenate([[0, k - 1], np.flatnonzero(wp.corner | (wp.hold_s > 0))]))
    t_stop = []
    for s in stops.tolist():
        corner = wp.corner[: s + 1].copy()
        corner[-1] = True
        prefix = replace(wp, index=wp.index[: s + 1], pos_enu_m=wp.pos_enu_m[: s + 1],
                         leg_speed_m_s=wp.leg_speed_m_s[:s], leg_light_on=wp.leg_light_on[:s],
                         corner=corner, hold_s=wp.hold_s[: s + 1])
        t_stop.append(px4_stroke_time_s(prefix, params, accept_radius_m) if s > 0
                      else float(wp.hold_s[0]))
    along = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(wp.pos_enu_m, axis=0),
                                                            axis=1))])
    out = np.zeros(k)
    out[stops] = t_stop
    for (a, b), (ta, tb) in zip(itertools.pairwise(stops.tolist()),
                                itertools.pairwise(t_stop), strict=True):
        if b - a > 1:  # flown through: from leaving a to arriving at b (before b's hold)
            span = max(along[b] - along[a], 1e-9)
            out[a + 1:b] = ta + (tb - wp.hold_s[b] - ta) * (along[a + 1:b] - along[a]) / span
    return out
