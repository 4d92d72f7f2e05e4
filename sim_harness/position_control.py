"""PX4's multicopter position controller (PositionControl), re-implemented on plain floats.

Cascade, NED frame:
  position error * MPC_XY_P / MPC_Z_P + velocity feed-forward -> velocity setpoint
  (horizontal norm limited to `vel_max_xy_m_s` keeping the feed-forward's priority as PX4's
  `constrainXY`; vertical to [-vel_max_up, vel_max_dn]);
  velocity PID (MPC_*_VEL_P/I/D_ACC, already in m/s^2 per m/s) + acceleration feed-forward
  -> acceleration setpoint; then the thrust direction with gravity, tilt-limited by
  MPC_TILTMAX_AIR, and the collective thrust (PX4 `_accelerationControl`).

A setpoint component given as None is not controlled at that level (PX4's NaN): e.g. velocity
only (no position) for landing descent or offboard velocity control.

Output: the commanded specific thrust vector (m/s^2, NED, i.e. what the rotors must produce per
unit mass; hovering = (0, 0, -g)) and the integrator state. Dynamics backends turn that into
attitude and thrust with their own lags.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

G_M_S2 = 9.80665

Vec3 = tuple[float, float, float]
OptVec3 = tuple[float | None, float | None, float | None]


@dataclass(frozen=True)
class ControlSetpoint:
    """One setpoint for the controller (NED, metres / m/s / m/s^2, yaw in rad).

    Any component may be None (not controlled at that level).
    """

    pos_ned_m: OptVec3 = (None, None, None)
    vel_ned_m_s: OptVec3 = (None, None, None)
    acc_ned_m_s2: OptVec3 = (None, None, None)
    yaw_rad: float | None = None


@dataclass
class ControlLimits:
    """Controller saturations (PX4 `setVelocityLimits`, `setTiltLimit`)."""

    vel_max_xy_m_s: float = 12.0
    vel_max_up_m_s: float = 3.6
    vel_max_dn_m_s: float = 1.8
    tilt_max_rad: float = math.radians(45.0)


def _constrain_xy(
    v0x: float, v0y: float, v1x: float, v1y: float, vmax: float
) -> tuple[float, float]:
    """PX4 ControlMath::constrainXY: keep v0 (P part) and add as much of v1 (ff) as fits."""
    sx, sy = v0x + v1x, v0y + v1y
    if math.hypot(sx, sy) <= vmax:
        return sx, sy
    n0 = math.hypot(v0x, v0y)
    if n0 >= vmax:
        return v0x / n0 * vmax, v0y / n0 * vmax
    n1 = math.hypot(v1x, v1y)
    if n1 < 1e-6:
        return sx, sy
    # find s in [0,1] with |v0 + s v1| = vmax
    a = n1 * n1
    b = 2.0 * (v0x * v1x + v0y * v1y)
    c = n0 * n0 - vmax * vmax
    s = (-b + math.sqrt(max(b * b - 4.0 * a * c, 0.0))) / (2.0 * a)
    return v0x + s * v1x, v0y + s * v1y


class PositionController:
    """PX4-like cascaded position/velocity controller (see module docstring).

    Gains are read from a parameter getter at `configure()`; call it again after a parameter
    change.
    """

    def __init__(self) -> None:
        self.kp_xy = 0.95
        self.kp_z = 1.0
        self.kv_p_xy, self.kv_i_xy, self.kv_d_xy = 1.8, 0.4, 0.2
        self.kv_p_z, self.kv_i_z, self.kv_d_z = 4.0, 2.0, 0.0
        self.limits = ControlLimits()
        self.reset()

    def configure(self, get) -> None:
        """Read gains from `get(name) -> float` (a ParamTable.get)."""
        self.kp_xy = get("MPC_XY_P")
        self.kp_z = get("MPC_Z_P")
        self.kv_p_xy = get("MPC_XY_VEL_P_ACC")
        self.kv_i_xy = get("MPC_XY_VEL_I_ACC")
        self.kv_d_xy = get("MPC_XY_VEL_D_ACC")
        self.kv_p_z = get("MPC_Z_VEL_P_ACC")
        self.kv_i_z = get("MPC_Z_VEL_I_ACC")
        self.kv_d_z = get("MPC_Z_VEL_D_ACC")
        self.limits.tilt_max_rad = math.radians(get("MPC_TILTMAX_AIR"))

    def reset(self) -> None:
        """Zero the integrators and the derivative memory (on arming)."""
        self.int_n = self.int_e = self.int_d = 0.0
        self._prev_vel: Vec3 | None = None
        self.vel_sp: Vec3 = (0.0, 0.0, 0.0)
        self.acc_sp: Vec3 = (0.0, 0.0, 0.0)

    def update(self, dt_s: float, pos: Vec3, vel: Vec3, sp: ControlSetpoint) -> Vec3:
        """One control step; returns the specific thrust vector command (NED, m/s^2)."""
        lim = self.limits
        # --- position -> velocity
        psp, vff, aff = sp.pos_ned_m, sp.vel_ned_m_s, sp.acc_ned_m_s2
        pvx = self.kp_xy * (psp[0] - pos[0]) if psp[0] is not None else 0.0
        pvy = self.kp_xy * (psp[1] - pos[1]) if psp[1] is not None else 0.0
        pvz = self.kp_z * (psp[2] - pos[2]) if psp[2] is not None else 0.0
        fx = vff[0] if vff[0] is not None else 0.0
        fy = vff[1] if vff[1] is not None else 0.0
        fz = vff[2] if vff[2] is not None else 0.0
        ctrl_vx = psp[0] is not None or vff[0] is not None
        ctrl_vy = psp[1] is not None or vff[1] is not None
        ctrl_vz = psp[2] is not None or vff[2] is not None
        vsx, vsy = _constrain_xy(pvx, pvy, fx, fy, lim.vel_max_xy_m_s)
        vsz = min(max(pvz + fz, -lim.vel_max_up_m_s), lim.vel_max_dn_m_s)
        # --- velocity -> acceleration
        if self._prev_vel is None or dt_s <= 0.0:
            dvx = dvy = dvz = 0.0
        else:
            dvx = (vel[0] - self._prev_vel[0]) / dt_s
            dvy = (vel[1] - self._prev_vel[1]) / dt_s
            dvz = (vel[2] - self._prev_vel[2]) / dt_s
        self._prev_vel = vel
        ex = vsx - vel[0] if ctrl_vx else 0.0
        ey = vsy - vel[1] if ctrl_vy else 0.0
        ez = vsz - vel[2] if ctrl_vz else 0.0
        ax = (self.kv_p_xy * ex + self.int_n - self.kv_d_xy * dvx) if ctrl_vx else 0.0
        ay = (self.kv_p_xy * ey + self.int_e - self.kv_d_xy * dvy) if ctrl_vy else 0.0
        az = (self.kv_p_z * ez + self.int_d - self.kv_d_z * dvz) if ctrl_vz else 0.0
        ax += aff[0] if aff[0] is not None else 0.0
        ay += aff[1] if aff[1] is not None else 0.0
        az += aff[2] if aff[2] is not None else 0.0
        # --- acceleration -> thrust vector, tilt limit (PX4 limitTilt on the body z axis)
        tx, ty, tz = ax, ay, az - G_M_S2  # specific force the rotors must give (NED)
        if tz > -0.1 * G_M_S2:  # never command less than 10 % of hover thrust upwards
            tz = -0.1 * G_M_S2
        txy = math.hypot(tx, ty)
        tilt = math.atan2(txy, -tz)
        sat_xy = False
        if tilt > lim.tilt_max_rad and txy > 1e-9:
            # keep the vertical component, shrink the horizontal one
            scale = (-tz) * math.tan(lim.tilt_max_rad) / txy
            tx, ty = tx * scale, ty * scale
            sat_xy = True
        # --- integrators with simple anti-windup (no integration along a saturated axis)
        if ctrl_vx and not sat_xy:
            self.int_n = min(max(self.int_n + self.kv_i_xy * ex * dt_s, -G_M_S2), G_M_S2)
        if ctrl_vy and not sat_xy:
            self.int_e = min(max(self.int_e + self.kv_i_xy * ey * dt_s, -G_M_S2), G_M_S2)
        if ctrl_vz:
            self.int_d = min(max(self.int_d + self.kv_i_z * ez * dt_s, -G_M_S2), G_M_S2)
        self.vel_sp = (vsx, vsy, vsz)
        self.acc_sp = (tx, ty, tz + G_M_S2)
        return (tx, ty, tz)
