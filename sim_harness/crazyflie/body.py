"""A small position-controlled point mass for the simulated Crazyflie, and its battery.

While the motors run, the controller tracks the planner's setpoint with feed-forward acceleration
plus a PD correction (natural frequency `omega_rad_s`, critically damped), the commanded
acceleration limited to `max_acc_m_s2` and the tilt-induced horizontal acceleration to the same
bound; linear drag acts on the true velocity. With the motors off it falls (drag-limited) to the
floor (z = 0) and stops there. Optional seeded gusts perturb the acceleration.

Battery: 1-cell LiPo from 4.2 V down to 3.0 V; it drains over `flight_endurance_s` of flight and
~20 times slower on the ground.
"""

from __future__ import annotations

import numpy as np

GRAVITY_M_S2 = 9.81


class PointMassBody:
    def __init__(
        self,
        pos_m=(0.0, 0.0, 0.0),
        *,
        omega_rad_s: float = 6.0,
        max_acc_m_s2: float = 12.0,
        drag_per_s: float = 0.3,
        gust_std_m_s2: float = 0.0,
        rng: np.random.Generator | None = None,
    ) -> None:
        self.pos_m = np.array(pos_m, float)
        self.vel_m_s = np.zeros(3)
        self.yaw_rad = 0.0
        self.omega = omega_rad_s
        self.max_acc = max_acc_m_s2
        self.drag = drag_per_s
        self.gust_std = gust_std_m_s2
        self.rng = rng if rng is not None else np.random.default_rng(0)

    def step(self, dt_s: float, motors_on: bool, sp=None) -> None:
        if motors_on and sp is not None:
            w = self.omega
            err_p, err_v = sp.pos_m - self.pos_m, sp.vel_m_s - self.vel_m_s
            acc = sp.acc_m_s2 + w * w * err_p + 2 * w * err_v
            acc = acc + self.drag * self.vel_m_s  # the controller compensates the drag it expects
            n = float(np.linalg.norm(acc))
            if n > self.max_acc:
                acc = acc * (self.max_acc / n)
            self.yaw_rad = float(sp.yaw_rad)
        else:
            acc = np.array([0.0, 0.0, -GRAVITY_M_S2])
        acc = acc - self.drag * self.vel_m_s
        if self.gust_std > 0 and motors_on:
            acc = acc + self.rng.normal(0.0, self.gust_std, 3)
        self.vel_m_s = self.vel_m_s + acc * dt_s
        self.pos_m = self.pos_m + self.vel_m_s * dt_s
        if self.pos_m[2] <= 0.0:
            self.pos_m[2] = 0.0
            if self.vel_m_s[2] < 0:
                self.vel_m_s[2] = 0.0
            if not motors_on:
                self.vel_m_s[:] = 0.0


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
