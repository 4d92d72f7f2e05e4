"""The simulated Crazyflie's body (the project's point-mass model + a position controller) and
its battery.

While the motors run, the controller tracks the planner's setpoint with feed-forward acceleration
plus a PD correction (natural frequency `omega_rad_s`, critically damped), the commanded
acceleration limited to `max_acc_m_s2`, and asks the point mass for the specific thrust that
gives it (gravity and the expected drag compensated); the model's thrust-vector lag
(`tilt_tau_s`) and drag make the tracking imperfect as on a real drone. With the motors off it
falls to the floor (z = 0) and stops there. Optional seeded gusts perturb the acceleration.

Battery: 1-cell LiPo from 4.2 V down to 3.0 V; it drains over `flight_endurance_s` of flight and
~20 times slower on the ground.
"""

from __future__ import annotations

import math

import numpy as np

from sim_harness.dynamics.pointmass import G_M_S2 as GRAVITY_M_S2
from sim_harness.dynamics.pointmass import PointMass


class PointMassBody:
    """The project's point-mass multirotor (`sim_harness.dynamics.pointmass.PointMass`, the
    same model the simulated PX4 vehicles fly) scaled to a Crazyflie, with the Crazyflie's
    position controller on top. Positions/velocities here are in the mocap frame (x, y, z up);
    the model works in NED (north = y, east = x, down = -z)."""

    def __init__(
        self,
        pos_m=(0.0, 0.0, 0.0),
        *,
        omega_rad_s: float = 6.0,
        max_acc_m_s2: float = 12.0,
        drag_per_s: float = 0.3,
        tilt_tau_s: float = 0.05,
        gust_std_m_s2: float = 0.0,
        rng: np.random.Generator | None = None,
    ) -> None:
        self.model = PointMass(drag_per_s=drag_per_s, tilt_tau_s=tilt_tau_s,
                               max_specific_thrust_m_s2=2.0 * GRAVITY_M_S2,
                               yaw_rate_max_rad_s=3.0)  # fmt: skip
        x, y, z = (float(v) for v in pos_m)
        self.model.pn, self.model.pe, self.model.pd = y, x, -z
        self.model.on_ground = z <= 0.0
        self.omega = omega_rad_s
        self.max_acc = max_acc_m_s2
        self.drag = drag_per_s
        self.gust_std = gust_std_m_s2
        self.rng = rng if rng is not None else np.random.default_rng(0)

    @property
    def pos_m(self) -> np.ndarray:
        m = self.model
        return np.array([m.pe, m.pn, -m.pd])

    @property
    def vel_m_s(self) -> np.ndarray:
        m = self.model
        return np.array([m.ve, m.vn, -m.vd])

    @property
    def yaw_rad(self) -> float:
        """Yaw in the mocap frame (from +x, counter-clockwise)."""
        return float((math.pi / 2 - self.model.yaw + math.pi) % (2 * math.pi) - math.pi)

    def step(self, dt_s: float, motors_on: bool, sp=None) -> None:
        thrust_ned = (0.0, 0.0, 0.0)
        yaw_ned = self.model.yaw
        if motors_on and sp is not None:
            w = self.omega
            pos, vel = self.pos_m, self.vel_m_s
            acc = sp.acc_m_s2 + w * w * (sp.pos_m - pos) + 2 * w * (sp.vel_m_s - vel)
            n = float(np.linalg.norm(acc))
            if n > self.max_acc:
                acc = acc * (self.max_acc / n)
            if self.gust_std > 0:
                acc = acc + self.rng.normal(0.0, self.gust_std, 3)
            # specific thrust = wanted acceleration - gravity + the drag the controller expects
            t = acc + self.drag * vel + np.array([0.0, 0.0, GRAVITY_M_S2])
            thrust_ned = (float(t[1]), float(t[0]), float(-t[2]))
            yaw_ned = math.pi / 2 - float(sp.yaw_rad)
        self.model.step(dt_s, thrust_ned, yaw_ned, motors_on and sp is not None)


class Battery:
    def __init__(self, *, flight_endurance_s: float = 420.0, charge_frac: float = 1.0) -> None:
        self.charge_frac = charge_frac
        self.endurance_s = flight_endurance_s

    def step(self, dt_s: float, flying: bool) -> None:
        rate = 1.0 / self.endurance_s if flying else 0.05 / self.endurance_s
        self.charge_frac = max(0.0, self.charge_frac - rate * dt_s)

    @property
    def voltage_v(self) -> float:
        return 3.0 + 1.2 * self.charge_frac

    @property
    def level_percent(self) -> int:
        return round(100 * self.charge_frac)
