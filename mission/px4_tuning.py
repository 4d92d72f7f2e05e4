"""The PX4 parameters a painted stroke needs in mission mode (the link sets and restores them),
and the planner's own model of the time PX4 takes to fly the waypoints with them.

Parameters (PX4 parameter reference; ranges as PX4 documents them):

- DO_CHANGE_SPEED sets the horizontal speed only; vertical legs fly at MPC_Z_V_AUTO_UP/DN
  (defaults 3 / 1.5 m/s) and overshoot: both are set to the fastest lit leg's speed, clipped to
  [0.5, 3] m/s (the documented minimum is 0.5; 3 is PX4's own climb default).
- The vertical acceptance is NAV_MC_ALT_RAD (0.8 m default): 0.2 m for painting (range 0.05–5).
- MPC_XY_CRUISE is the speed used before the first DO_CHANGE_SPEED: the plan's fastest leg.
- MPC_XY_P (horizontal position gain, default 0.95, range 0–2) → 1.8: after every corner the
  cross-track error decays at this rate. Only the outer position loop is changed: the velocity
  loop (MPC_XY_VEL_*_ACC) and the attitude loops — the airframe-specific tuning — are left
  alone, and 1.8 keeps a margin below the documented maximum of 2.
- MPC_ACC_HOR (default 3, range 2–15) → 4: below MPC_ACC_HOR_MAX's default 5, so it never asks
  more of the airframe than its own manual-mode limit.
- MPC_JERK_AUTO (default 4, range 1–80) → at least `base_jerk_m_s3` = 6 (each stop costs less
  with a higher jerk, see the model below), raised for legs that PX4 would otherwise fly slower
  than planned, up to `max_jerk_m_s3` = 8 (no airframe is made twice as jerky as PX4's default
  without a test flight). Legs that still cannot reach their speed are counted in
  `speed_capped_legs` (informational: PX4 flies them slower).

The timing model is the planner's own, a closed-form per-run model whose constants were fitted
to measured PX4 flights — not PX4's trajectory code (the simulator, `sim_harness`, re-implements
that one; the two share no code and are checked against PX4 separately):

- The stroke is cut into runs at forced stops (corners, pen changes, holds, the ends). A run
  starts from rest with a jerk-limited ramp (jerk MPC_JERK_AUTO, acceleration MPC_ACC_HOR or
  MPC_ACC_UP/DOWN_MAX), cruises, and brakes: at the acceleration limit down to the speed a·τ,
  then as a first-order approach (speed = distance to go / τ) until the acceptance radius
  (param2; NAV_MC_ALT_RAD vertically) is reached. τ = K·a/j, the only time a and j make; K is
  fitted: K_XY = 2.25 horizontally, K_Z = 1.6 vertically.
- Inside a run, a waypoint PX4 flies through (a curve) is passed no faster than this braking
  model could stop within the leg after it, nor faster than a turn on the arc tangent to both
  legs one acceptance radius from the waypoint allows at MPC_XY_TRAJ_P·MPC_ACC_HOR lateral
  acceleration; vertical speeds are not capped there (PX4 climbs through them at
  MPC_Z_V_AUTO_UP/DN). The axes of a diagonal run are time-synchronized (the slower counts).

Checked against (tests/mission/test_px4_timing_traces.py, tests/px4/test_px4_single.py):
the real PX4 SITL traces in ../shared/data/px4_sitl (PX4 main 2026-03, SIH quadrotor, defaults
a 3, j 4), time from leaving the first corner to PX4 accepting the last waypoint (its mission
progress): corner waypoints 32.5 s measured / 32.1 planned, 1 m waypoints with Z speeds 1 m/s
37.6 / 38.4, 1 m waypoints with PX4's default Z speeds 31.6 / 31.4; PX4 passed the 1 m
waypoints at 0.61 m/s, the model 0.61. Waypoints 0.25 m apart, closer than the acceptance
radius (the planner never emits those), flew 61.8 s: outside the model (it says 89). The data
README's times (35/40/33/62 s) run until the vehicle has crept onto the last corner, after PX4
accepted it. On real PX4 SITL with the painting parameters (the px4 tier's 5 m square at
1 m/s, 0.1 s corner holds): the waypoints accepted at 7.3 / 13.7 / 20.0 / 26.0 s, the model
6.8 / 13.2 / 20.0 / 26.0 s (PX4's first run starts with a turn-around); the tier records it
as `mission_timing`.
Use it for "time vs plan": length / speed ignores the stops.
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
#: the braking model's τ = K · a / j, fitted to the recorded PX4 flights (see module doc)
APPROACH_K_XY = 2.2
APPROACH_K_Z = 1.45
#: what each stop costs beyond the braking model: the vehicle trails its own trajectory and
#: PX4 accepts a waypoint on the vehicle's position (fitted with the K above)
STOP_SETTLE_S = 0.4
#: MPC_XY_TRAJ_P, PX4's default share of MPC_ACC_HOR used in turns
TRAJ_P_DEFAULT = 0.5


def approach_tau_s(acc_m_s2: float, jerk_m_s3: float, k: float = APPROACH_K_XY) -> float:
    """τ of the braking model's first-order approach (s)."""
    return k * acc_m_s2 / jerk_m_s3


def braking_distance_m(speed_m_s: float, acc_m_s2: float, tau_s: float) -> float:
    """Distance the braking model needs to stop from `speed_m_s`."""
    if speed_m_s <= acc_m_s2 * tau_s:
        return speed_m_s * tau_s
    return (speed_m_s * speed_m_s + (acc_m_s2 * tau_s) ** 2) / (2.0 * acc_m_s2)


def _stop_speed(distance_m: np.ndarray | float, acc_m_s2: float, tau_s: float) -> np.ndarray:
    """The speed from which the braking model stops within `distance_m` (inverse of
    `braking_distance_m`)."""
    d = np.maximum(np.asarray(distance_m, dtype=float), 0.0)
    decel = np.sqrt(np.maximum(2.0 * acc_m_s2 * d - (acc_m_s2 * tau_s) ** 2, 0.0))
    return np.where(d <= acc_m_s2 * tau_s * tau_s, d / tau_s, decel)


def pass_speed_m_s(next_leg_m: np.ndarray | float, acc_m_s2: float = 3.0,
                   jerk_m_s3: float = 4.0, k: float = APPROACH_K_XY) -> np.ndarray:
    """The fastest the planner expects PX4 to pass a waypoint `next_leg_m` before the next
    one: the speed from which the braking model stops within that distance (m/s)."""
    return _stop_speed(next_leg_m, acc_m_s2, approach_tau_s(acc_m_s2, jerk_m_s3, k))


def turn_speed_m_s(deflection_rad: float, accept_m: float, lateral_acc_m_s2: float) -> float:
    """Speed through a waypoint where the path turns by `deflection_rad` (0 = straight on), on
    the arc tangent to both legs `accept_m` from the waypoint (radius accept / tan(θ/2))."""
    half = 0.5 * min(max(deflection_rad, 0.0), math.pi)
    if half < 1e-9:
        return math.inf
    return math.sqrt(lateral_acc_m_s2 * accept_m / math.tan(half))


def _jerk_to_pass(next_leg_m: float, speed_m_s: float, acc_m_s2: float, k: float) -> float:
    """Smallest MPC_JERK_AUTO with which the braking model passes at `speed_m_s` a waypoint
    `next_leg_m` before the next one (inf: no jerk does)."""
    v, d, a = speed_m_s, next_leg_m, acc_m_s2
    if v <= 0.0:
        return 0.0
    if v * v <= a * d:
        tau_max = d / v
    elif 2.0 * a * d > v * v:
        tau_max = math.sqrt(2.0 * a * d - v * v) / a
    else:
        return math.inf
    return k * a / tau_max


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
    for leg, nxt in _flowing_legs(wp):
        j_needed = max(j_needed, _jerk_to_pass(nxt, float(wp.leg_speed_m_s[leg]), a,
                                               APPROACH_K_XY))
    j = float(min(j_needed, max(max_jerk_m_s3, base_jerk_m_s3)))
    if j != PX4_DEFAULTS["MPC_JERK_AUTO"]:
        params["MPC_JERK_AUTO"] = round(j, 2)
    return params


def _flowing_legs(wp: WaypointPlan) -> list[tuple[int, float]]:
    """(leg k, horizontal length of leg k+1) for every leg that ends at a waypoint PX4 flies
    through (not a corner, pen change, hold or the end) with horizontal motion after it."""
    if len(wp) < 3:
        return []
    h = np.linalg.norm(np.diff(wp.pos_enu_m[:, :2], axis=0), axis=1)
    through = ~(wp.corner | (wp.hold_s > 0))
    return [(k, float(h[k + 1])) for k in range(len(h) - 1)
            if through[k + 1] and h[k] > 0 and h[k + 1] > 0]


def speed_capped_legs(wp: WaypointPlan, params: dict[str, float]) -> int:
    """How many flowing legs PX4 will still fly slower than planned with `params`."""
    a = params.get("MPC_ACC_HOR", PX4_DEFAULTS["MPC_ACC_HOR"])
    j = params.get("MPC_JERK_AUTO", PX4_DEFAULTS["MPC_JERK_AUTO"])
    return sum(1 for leg, nxt in _flowing_legs(wp)
               if float(pass_speed_m_s(nxt, a, j)) < wp.leg_speed_m_s[leg] * 0.999)


def _ramp(v: float, acc: float, jerk: float) -> tuple[float, float]:
    """(time, distance) of a jerk-limited ramp from rest to `v` (symmetric S-curve)."""
    t = v / acc + acc / jerk if v * jerk >= acc * acc else 2.0 * math.sqrt(v / jerk)
    return t, 0.5 * v * t


def rest_to_rest_time_s(length_m: float, speed_m_s: float, acc_m_s2: float,
                        jerk_m_s3: float) -> float:
    """Shortest time to move `length_m` from rest to rest under speed, acceleration and jerk
    limits (one axis, symmetric S-curves)."""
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


def braking_s(speed_m_s: float, acc_m_s2: float, tau_s: float,
              accept_m: float) -> tuple[float, float]:
    """(time, distance) the braking model takes from `speed_m_s` until it is within
    `accept_m` of the stop: at the acceleration limit down to a·τ, then the first-order
    approach (see module doc)."""
    a = acc_m_s2
    d0 = braking_distance_m(speed_m_s, a, tau_s)
    if d0 <= accept_m:
        return 0.0, 0.0
    d_tail = a * tau_s * tau_s  # below this distance to go the approach is first-order
    t = 0.0
    if d0 > d_tail:
        v_end = float(_stop_speed(max(d_tail, accept_m), a, tau_s))
        t += (speed_m_s - v_end) / a
    if min(d0, d_tail) > accept_m:
        t += tau_s * math.log(min(d0, d_tail) / accept_m)
    return t, d0 - accept_m


def stop_run_time_s(length_m: float, speed_m_s: float, acc_m_s2: float, jerk_m_s3: float,
                    accept_m: float, k: float = APPROACH_K_XY) -> float:
    """The model's time from rest to within `accept_m` of a stop `length_m` away at
    `speed_m_s` (S-curve ramp, cruise, braking; see module doc)."""
    if length_m <= accept_m or speed_m_s <= 0.0:
        return 0.0
    tau = approach_tau_s(acc_m_s2, jerk_m_s3, k)

    def run(v: float) -> tuple[float, float]:
        t_a, d_a = _ramp(v, acc_m_s2, jerk_m_s3)
        t_b, d_b = braking_s(v, acc_m_s2, tau, accept_m)
        return t_a + t_b, d_a + d_b + accept_m

    t, d = run(speed_m_s)
    if d <= length_m:
        return t + (length_m - d) / speed_m_s + STOP_SETTLE_S
    lo, hi = 0.0, speed_m_s  # too short to reach the speed: the peak speed it reaches
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if run(mid)[1] <= length_m else (lo, mid)
    t, d = run(lo)
    return t + max(length_m - d, 0.0) / max(lo, 1e-6) + STOP_SETTLE_S


def _run_overhead_s(length_m: float, v_in: float, v_out: float, acc: float, jerk: float,
                    accept_m: float, k: float) -> float:
    """Time a run costs beyond its legs' length / speed: the ramp from rest at `v_in`, the
    braking from `v_out`, less the acceptance radius; a run too short for both is flown as one
    rest-to-rest run at the slower speed."""
    if length_m <= accept_m:
        return 0.0
    tau = approach_tau_s(acc, jerk, k)
    t_a, d_a = _ramp(v_in, acc, jerk)
    t_b, d_b = braking_s(v_out, acc, tau, accept_m)
    if d_a + d_b + accept_m <= length_m:
        return (t_a - d_a / v_in) + (t_b - (d_b + accept_m) / v_out) + STOP_SETTLE_S
    v = min(v_in, v_out)
    return stop_run_time_s(length_m, v, acc, jerk, accept_m, k) - length_m / v


def _flown_speeds(pts: np.ndarray, speeds: np.ndarray, a_h: float, j: float,
                  turn_acc: float, accept_m: float) -> np.ndarray:
    """Horizontal speed of each leg of a run: the planned speed, no faster than the model
    passes the waypoint the leg ends at when it is flown through (all but the last)."""
    h = np.linalg.norm(np.diff(pts[:, :2], axis=0), axis=1)
    v = np.maximum(speeds.astype(float), 1e-3)
    for k in range(len(h) - 1):
        u, w = pts[k + 1, :2] - pts[k, :2], pts[k + 2, :2] - pts[k + 1, :2]
        nu, nw = float(np.linalg.norm(u)), float(np.linalg.norm(w))
        turn = math.inf
        if nu > 1e-6 and nw > 1e-6:
            theta = math.acos(float(np.clip(u @ w / (nu * nw), -1.0, 1.0)))
            turn = turn_speed_m_s(theta, accept_m, turn_acc)
        cap = float(pass_speed_m_s(h[k + 1], a_h, j)) if h[k + 1] > 0 else math.inf
        v[k] = min(v[k], max(min(cap, turn), 1e-3))
    return v


def _run_time_s(pts: np.ndarray, speeds: np.ndarray, p: Mapping[str, float],
                accept_m: float) -> float:
    """The model's time for one run between forced stops (points `pts`, leg speeds)."""
    j, a_h, alt_r = p["MPC_JERK_AUTO"], p["MPC_ACC_HOR"], p["NAV_MC_ALT_RAD"]
    d = np.diff(pts, axis=0)
    h = np.linalg.norm(d[:, :2], axis=1)
    v_h = _flown_speeds(pts, speeds, a_h, j, p.get("MPC_XY_TRAJ_P", TRAJ_P_DEFAULT) * a_h,
                        accept_m)
    v_z = np.where(d[:, 2] >= 0, p["MPC_Z_V_AUTO_UP"], p["MPC_Z_V_AUTO_DN"])
    cruise = float(np.maximum(h / v_h, np.abs(d[:, 2]) / v_z).sum())
    moving = np.flatnonzero(h > 1e-9)
    over_h = (_run_overhead_s(float(h.sum()), float(v_h[moving[0]]), float(v_h[moving[-1]]),
                              a_h, j, accept_m, APPROACH_K_XY) if moving.size else 0.0)
    up = d[:, 2].sum() >= 0
    vz = p["MPC_Z_V_AUTO_UP"] if up else p["MPC_Z_V_AUTO_DN"]
    acc_z = p["MPC_ACC_UP_MAX"] if up else p["MPC_ACC_DOWN_MAX"]
    over_z = _run_overhead_s(float(np.abs(d[:, 2]).sum()), vz, vz, acc_z, j, alt_r,
                             APPROACH_K_Z)
    return cruise + max(over_h, over_z, 0.0)


def px4_stroke_time_s(wp: WaypointPlan, params: dict[str, float] | None = None,
                      accept_radius_m: float = 0.3) -> float:
    """Time PX4 needs from the first to the last waypoint of `wp` with `params` set (see
    module doc); holds (param1) included. `params` default: `px4_params_for(wp)`;
    `accept_radius_m`: the items' param2."""
    if len(wp) < 2:
        return float(wp.hold_s.sum()) if len(wp) else 0.0
    p = dict(PX4_DEFAULTS, **(px4_params_for(wp) if params is None else params))
    stops = np.flatnonzero(wp.corner | (wp.hold_s > 0))
    stops = np.unique(np.concatenate([[0, len(wp) - 1], stops]))
    total = float(wp.hold_s.sum())
    for a, b in itertools.pairwise(stops.tolist()):
        total += _run_time_s(wp.pos_enu_m[a:b + 1], wp.leg_speed_m_s[a:b], p, accept_radius_m)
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
