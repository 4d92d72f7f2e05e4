"""Point-mass multirotor: thrust vector with a first-order attitude/thrust lag, linear drag
relative to the air, gravity, flat ground.

Calibrated against PX4's SIH quadrotor (the simulator behind the traces in
/work/shared/data/px4_sitl): linear drag 1.0 (N per m/s on 1 kg, SIH_KDV / SIH_MASS), and two
first-order lags standing in for what lies between PX4's thrust-vector setpoint and the force:
the horizontal part needs the airframe to tilt (attitude and rate loops, motors): 0.30 s, the
vertical part only the motors: 0.10 s (`PX4_TILT_TAU_S`, `PX4_THRUST_TAU_S`: what
`make_dynamics("pointmass")` builds; the class defaults keep one 0.10 s lag for other
airframes). The horizontal lag is fitted to PX4's along-track error
profile in `rtk_O_smooth_posvelacc_drag1_v1` (feed-forward offboard, 50 Hz setpoints): PX4
trails the start of each side by 0.30 m and overshoots its end by 0.17-0.21 m; with a single
0.10 s lag the model did half of both (rms difference of the profiles 6.2 cm → 2.7 cm at 0.30 s,
the vertical profile unchanged at 1.3 cm).
Plain floats; ~ a few microseconds per step.
"""

from __future__ import annotations

import math

G_M_S2 = 9.80665
PX4_TILT_TAU_S = 0.30
PX4_THRUST_TAU_S = 0.10


class PointMass:
    """See module docstring. `drag_per_s`: linear drag coefficient / mass (1/s); `tilt_tau_s`
    the lag of the horizontal thrust, `thrust_tau_s` of the vertical one (None: the same)."""

    def __init__(
        self,
        *,
        drag_per_s: float = 1.0,
        tilt_tau_s: float = 0.10,
        thrust_tau_s: float | None = None,
        max_specific_thrust_m_s2: float = 2.0 * G_M_S2,
        yaw_rate_max_rad_s: float = 1.0,
    ) -> None:
        self.drag_per_s = drag_per_s
        self.tilt_tau_s = tilt_tau_s
        self.thrust_tau_s = tilt_tau_s if thrust_tau_s is None else thrust_tau_s
        self.max_thrust = max_specific_thrust_m_s2
        self.yaw_rate_max = yaw_rate_max_rad_s
        self.pn = self.pe = self.pd = 0.0
        self.vn = self.ve = self.vd = 0.0
        self.roll = self.pitch = self.yaw = 0.0
        self.rollspeed = self.pitchspeed = self.yawspeed = 0.0
        self.on_ground = True
        self._tn = self._te = 0.0
        self._td = 0.0  # actual specific thrust (NED), 0 when motors off
        self._wn = self._we = self._wd = 0.0

    def place(self, n_m: float, e_m: float, d_m: float, *, hovering: bool = True) -> None:
        """Put the body at rest at NED (n, e, d); `hovering` starts with hover thrust."""
        self.pn, self.pe, self.pd = float(n_m), float(e_m), min(float(d_m), 0.0)
        self.vn = self.ve = self.vd = 0.0
        self.on_ground = self.pd >= 0.0 and not hovering
        self._tn = self._te = 0.0
        self._td = -G_M_S2 if hovering else 0.0

    def set_wind(self, wind_ned_m_s: tuple[float, float, float]) -> None:
        self._wn, self._we, self._wd = (float(w) for w in wind_ned_m_s)

    def step(
        self,
        dt_s: float,
        thrust_cmd_ned_m_s2: tuple[float, float, float],
        yaw_cmd_rad: float,
        motors_on: bool,
    ) -> None:
        if dt_s <= 0.0:
            return
        cn, ce, cd = thrust_cmd_ned_m_s2 if motors_on else (0.0, 0.0, 0.0)
        mag = math.sqrt(cn * cn + ce * ce + cd * cd)
        if mag > self.max_thrust:
            s = self.max_thrust / mag
            cn, ce, cd = cn * s, ce * s, cd * s
        k = 1.0 - math.exp(-dt_s / self.tilt_tau_s)
        self._tn += k * (cn - self._tn)
        self._te += k * (ce - self._te)
        self._td += (1.0 - math.exp(-dt_s / self.thrust_tau_s)) * (cd - self._td)
        # yaw: rate-limited towards the command
        dyaw = (yaw_cmd_rad - self.yaw + math.pi) % (2.0 * math.pi) - math.pi
        lim = self.yaw_rate_max * dt_s
        dyaw = max(-lim, min(lim, dyaw))
        self.yaw = (self.yaw + dyaw + math.pi) % (2.0 * math.pi) - math.pi
        self.yawspeed = dyaw / dt_s
        # accelerations
        kd = self.drag_per_s
        an = self._tn - kd * (self.vn - self._wn)
        ae = self._te - kd * (self.ve - self._we)
        ad = self._td + G_M_S2 - kd * (self.vd - self._wd)
        if self.on_ground and ad >= 0.0:
            self.vn = self.ve = self.vd = 0.0
            self.pd = 0.0
        else:
            self.on_ground = False
            self.vn += an * dt_s
            self.ve += ae * dt_s
            self.vd += ad * dt_s
            self.pn += self.vn * dt_s
            self.pe += self.ve * dt_s
            self.pd += self.vd * dt_s
            if self.pd >= 0.0:
                self.pd = 0.0
                if self.vd > 0.0:
                    self.vd = 0.0
                if ad >= 0.0:
                    self.on_ground = True
                    self.vn = self.ve = 0.0
        # attitude from the thrust direction and yaw
        cy, sy = math.cos(self.yaw), math.sin(self.yaw)
        fx = cy * self._tn + sy * self._te
        fy = -sy * self._tn + cy * self._te
        up = max(-self._td, 1e-6)
        roll = math.atan2(fy, math.hypot(fx, up))
        pitch = math.atan2(-fx, up)
        self.rollspeed = (roll - self.roll) / dt_s
        self.pitchspeed = (pitch - self.pitch) / dt_s
        self.roll, self.pitch = roll, pitch
