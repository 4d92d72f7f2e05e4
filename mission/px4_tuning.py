"""The PX4 parameters a painted stroke needs in mission mode (the link sets and restores them).

From the PX4 SITL measurements in DESIGN.md:

- DO_CHANGE_SPEED sets the horizontal speed only; vertical legs fly at MPC_Z_V_AUTO_UP/DN
  (defaults 3 / 1.5 m/s) and overshoot: both are set to the fastest lit leg's speed.
- The vertical acceptance is NAV_MC_ALT_RAD (0.8 m default): 0.2 m for painting.
- MPC_XY_CRUISE is the speed used before the first DO_CHANGE_SPEED: the plan's fastest leg.
- PX4 caps the horizontal speed at a waypoint so that it could stop at the next one:
  v_max(d) = (−b + sqrt(b² + 8·a·d)) / 2 with b = 4a²/j, a = MPC_ACC_HOR, j = MPC_JERK_AUTO
  (0.16 m/s at 0.25 m, 0.62 at 1 m, 3.0 at 6 m with the defaults a = 3, j = 4 — the measured
  figures). For every leg that does not end at a forced stop (corner, pen change, end) the jerk
  needed to reach the leg's planned speed is j = 4a²v / (2ad − v²); MPC_JERK_AUTO is raised to
  the largest such value, within [default 4, `max_jerk_m_s3` = 8] (a conservative cap: the
  measured 9/21 cm flight used the default 4; a real airframe should not be made twice as
  jerky without a test flight). Legs that still cannot reach their speed are counted in
  `speed_capped_legs` (reported in summary.json, informational: PX4 flies them slower).
"""

from __future__ import annotations

import numpy as np

from mission.waypoints import WaypointPlan

PX4_DEFAULTS: dict[str, float] = {
    "MPC_Z_V_AUTO_UP": 3.0,
    "MPC_Z_V_AUTO_DN": 1.5,
    "NAV_MC_ALT_RAD": 0.8,
    "MPC_XY_CRUISE": 5.0,
    "MPC_ACC_HOR": 3.0,
    "MPC_JERK_AUTO": 4.0,
}


def px4_waypoint_speed_cap(distance_m: np.ndarray | float, acc_m_s2: float = 3.0,
                           jerk_m_s3: float = 4.0) -> np.ndarray:
    """PX4's horizontal speed cap at a waypoint `distance_m` before the next one (m/s)."""
    d = np.asarray(distance_m, dtype=float)
    b = 4.0 * acc_m_s2**2 / jerk_m_s3
    return 0.5 * (-b + np.sqrt(b * b + 8.0 * acc_m_s2 * d))


def px4_params_for(wp: WaypointPlan, alt_acceptance_m: float = 0.2,
                   max_jerk_m_s3: float = 8.0) -> dict[str, float]:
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
    }
    a = PX4_DEFAULTS["MPC_ACC_HOR"]
    j_needed = PX4_DEFAULTS["MPC_JERK_AUTO"]
    if len(wp) >= 3:
        d_h = np.linalg.norm(np.diff(wp.pos_enu_m[:, :2], axis=0), axis=1)
        v = wp.leg_speed_m_s
        flowing = ~wp.corner[1:]  # legs ending at a waypoint PX4 may pass without stopping
        den = 2 * a * d_h - v**2
        ok = flowing & (den > 0) & (v > 0)
        if ok.any():
            j_needed = max(j_needed, float((4 * a * a * v[ok] / den[ok]).max()))
    j = float(min(j_needed, max_jerk_m_s3))
    if j > PX4_DEFAULTS["MPC_JERK_AUTO"]:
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
