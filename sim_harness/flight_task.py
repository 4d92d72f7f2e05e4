"""PX4's auto flight task (FlightTaskAuto), re-implemented: a navigator triplet -> smoothed
position/velocity/acceleration setpoints for the position controller.

- Leg handling as PX4 `_getCurrentState`: when the target is behind the vehicle it flies
  straight to it (the back-tracking seen when param2 is too small); when the vehicle is off the
  track by more than the acceptance radius it first returns to the closest point of the leg.
- Limits per axis as PX4 `_updateTrajConstraints`: horizontal MPC_JERK_AUTO / MPC_ACC_HOR /
  MPC_XY_VEL_MAX with the cruise speed (DO_CHANGE_SPEED or MPC_XY_CRUISE); vertical up
  MPC_ACC_UP_MAX / MPC_Z_V_AUTO_UP, down MPC_ACC_DOWN_MAX / MPC_Z_V_AUTO_DN; take-off below
  MPC_LAND_ALT1 at MPC_TKO_SPEED with the MPC_TKO_RAMP_T ramp.
- Landing: hold the horizontal position, descend at a speed interpolated between
  MPC_LAND_SPEED (below MPC_LAND_ALT2) and MPC_Z_VEL_MAX_DN (above MPC_LAND_ALT1).
"""

from __future__ import annotations

import math

from sim_harness.navigator import WP_LAND, WP_LOITER, WP_TAKEOFF, Triplet
from sim_harness.params import ParamTable
from sim_harness.position_control import ControlSetpoint
from sim_harness.position_smoothing import PositionSmoother

Vec3 = tuple[float, float, float]


def _interp(x: float, x0: float, x1: float, y0: float, y1: float) -> float:
    if x <= x0:
        return y0
    if x >= x1:
        return y1
    return y0 + (x - x0) / (x1 - x0) * (y1 - y0)


class FlightTaskAuto:
    """See module docstring. `activate()` on every change of behaviour; `update()` each step."""

    def __init__(self, params: ParamTable) -> None:
        self.params = params
        self.smoother = PositionSmoother()
        self._unsmoothed_vd = 0.0
        self._triplet: Triplet | None = None
        self._target: Vec3 = (0.0, 0.0, 0.0)
        self._prev_wp: Vec3 = (0.0, 0.0, 0.0)
        self._next_wp: Vec3 = (0.0, 0.0, 0.0)
        self._state = "none"
        self._land_xy: tuple[float, float] | None = None
        self.want_takeoff = False

    def activate(self, pos: Vec3, vel: Vec3, acc: Vec3 = (0.0, 0.0, 0.0)) -> None:
        """Start from the vehicle's state (PX4 resets the smoothing to the last setpoint)."""
        self.smoother.reset(pos, vel, acc)
        self._triplet = None
        self._land_xy = None

    def _leg_state(self, pos: Vec3, tr: Triplet, prev: Vec3) -> str:
        tx, ty = tr.current[0], tr.current[1]
        ux, uy = tx - prev[0], ty - prev[1]
        n = math.hypot(ux, uy)
        if n < 1e-6:
            return "none"
        ux, uy = ux / n, uy / n
        ptx, pty = tx - pos[0], ty - pos[1]
        ppx, ppy = pos[0] - prev[0], pos[1] - prev[1]
        s = ppx * ux + ppy * uy
        self._closest = (prev[0] + ux * s, prev[1] + uy * s, tr.current[2])
        if ux * ptx + uy * pty < 0.0:
            return "target_behind"
        if s < 0.0 and math.hypot(ppx, ppy) > tr.accept_radius_m:
            return "previous_infront"
        if math.hypot(pos[0] - self._closest[0], pos[1] - self._closest[1]) > tr.accept_radius_m:
            return "offtrack"
        return "none"

    def _internal_waypoints(self, pos: Vec3, tr: Triplet) -> None:
        prev = tr.prev if tr.prev is not None else pos
        nxt = tr.next if (tr.next is not None and tr.kind != WP_LOITER) else tr.current
        changed = tr is not self._triplet
        state = self._leg_state(pos, tr, prev)
        if changed or state != self._state or state == "offtrack":
            if state == "target_behind":
                self._target, self._prev_wp, self._next_wp = tr.current, pos, nxt
            elif state == "previous_infront":
                self._target, self._prev_wp, self._next_wp = prev, pos, tr.current
            elif state == "offtrack":
                self._target, self._prev_wp, self._next_wp = self._closest, pos, tr.current
            else:
                self._target, self._prev_wp, self._next_wp = tr.current, prev, nxt
        self._state = state
        if changed and tr.prev is None:
            self._prev_wp = pos
        self._triplet = tr

    def update(self, dt_s: float, pos: Vec3, vel: Vec3, tr: Triplet) -> ControlSetpoint:
        """One step of setpoint generation for the triplet `tr` (NED, from home)."""
        if tr.kind == WP_LAND:
            return self._land(dt_s, pos, tr)
        p = self.params
        sm = self.smoother
        self._internal_waypoints(pos, tr)
        cruise = tr.cruise_speed_m_s if tr.cruise_speed_m_s else p.get("MPC_XY_CRUISE")
        cruise = min(cruise, p.get("MPC_XY_VEL_MAX"))
        sm.cruise_speed_m_s = cruise
        sm.accept_radius_m = tr.accept_radius_m
        sm.alt_accept_radius_m = p.get("NAV_MC_ALT_RAD")
        sm.turn_acc_scale = p.get("MPC_XY_TRAJ_P")
        sm.max_err_xy_m = p.get("MPC_XY_ERR_MAX")
        z_acc, z_vel = self._z_limits(pos, tr)
        sm.set_limits(
            jerk_m_s3=p.get("MPC_JERK_AUTO"),
            acc_xy_m_s2=p.get("MPC_ACC_HOR"),
            vel_xy_m_s=p.get("MPC_XY_VEL_MAX"),
            acc_z_m_s2=z_acc,
            vel_z_m_s=z_vel,
        )
        v = sm.velocity_target(self._prev_wp, self._target, self._next_wp, False)
        self._unsmoothed_vd = v[2]
        self.want_takeoff = v[2] < -0.3
        sm.update(pos, v, dt_s)
        return ControlSetpoint(sm.pos, sm.vel, sm.acc, tr.yaw_rad)

    def _z_limits(self, pos: Vec3, tr: Triplet) -> tuple[float, float]:
        """(acceleration, speed) limits of the vertical axis: up or down as the last target
        went, the take-off speed and ramp below MPC_LAND_ALT1."""
        p = self.params
        if self._unsmoothed_vd < 0.0:  # going up
            z_acc, z_vel = p.get("MPC_ACC_UP_MAX"), p.get("MPC_Z_V_AUTO_UP")
            if tr.kind == WP_TAKEOFF and -pos[2] < p.get("MPC_LAND_ALT1"):
                z_vel = p.get("MPC_TKO_SPEED")
                z_acc = min(z_acc, z_vel / p.get("MPC_TKO_RAMP_T"))
                self.smoother.force_z(pos[2])
            return z_acc, z_vel
        return p.get("MPC_ACC_DOWN_MAX"), p.get("MPC_Z_V_AUTO_DN")

    def _land(self, dt_s: float, pos: Vec3, tr: Triplet) -> ControlSetpoint:
        """Landing: hold the horizontal position, descend at the altitude-dependent speed."""
        p = self.params
        sm = self.smoother
        if self._land_xy is None or tr is not self._triplet:
            self._land_xy = (
                (pos[0], pos[1]) if math.isnan(tr.current[0]) else (tr.current[0], tr.current[1])
            )
            self._triplet = tr
        vz = _interp(
            -pos[2],
            p.get("MPC_LAND_ALT2"),
            p.get("MPC_LAND_ALT1"),
            p.get("MPC_LAND_SPEED"),
            p.get("MPC_Z_VEL_MAX_DN"),
        )
        sm.set_limits(
            jerk_m_s3=p.get("MPC_JERK_AUTO"),
            acc_xy_m_s2=p.get("MPC_ACC_HOR"),
            vel_xy_m_s=p.get("MPC_XY_VEL_MAX"),
            acc_z_m_s2=p.get("MPC_ACC_DOWN_MAX"),
            vel_z_m_s=max(vz, p.get("MPC_Z_V_AUTO_DN")),
        )
        sm.cruise_speed_m_s = p.get("MPC_XY_CRUISE")
        sm.accept_radius_m = tr.accept_radius_m
        tgt = (self._land_xy[0], self._land_xy[1], sm.pos[2])
        v = sm.velocity_target(tgt, tgt, tgt, True)
        sm.update(pos, (v[0], v[1], vz), dt_s)
        self.want_takeoff = False
        return ControlSetpoint(sm.pos, sm.vel, sm.acc, tr.yaw_rad)
