"""PX4's auto-mode trajectory generator, re-implemented: jerk-limited per-axis velocity smoothing
driven by a speed target that lets the vehicle stop (or turn) at the next waypoints.

This is what makes PX4 slow and loose on dense waypoints (see DESIGN.md, "How PX4 follows a
painted stroke"), so the simulator reproduces it from the same parameters instead of a kinder
planner:

- `max_speed_from_distance`: the speed from which the vehicle can still reach `final_speed_m_s`
  within a distance under a jerk and acceleration limit (PX4 `computeMaxSpeedFromDistance`);
  jerk 4, accel 3 -> 0.16 m/s at 0.25 m, 0.62 m/s at 1 m, 3.0 m/s at 6 m.
- `max_speed_in_turn`: the speed to enter a corner of angle alpha on a circle tangent to both legs
  inside the acceptance radius (PX4 `computeMaxSpeedInWaypoint`).
- `xy_speed_from_waypoints`: horizontal speed limit from (trajectory position, target, next);
  waypoints closer than the acceptance radius force a stop at the target.
- `z_speed_to_target`: vertical speed limit to the target altitude, full speed through
  intermediate altitudes (that is where the 1-2 m overshoot at the top of a climb comes from).
- `coupled_velocity`: the velocity target, ONE 3-D direction to the crossing point scaled until
  both the horizontal and the vertical limit hold (PX4 `_generateVelocitySetpoint` with
  `clampToXYNorm` / `clampToZNorm`): a leg that changes altitude is flown on its straight line.
- `AxisSmoother`: PX4 `VelocitySmoothing` (minimum-time jerk-limited velocity change, T1/T2/T3).
- `PositionSmoother`: three axes time-synchronized, with PX4's time stretch when the vehicle
  lags the trajectory by up to MPC_XY_ERR_MAX.

Plain floats and `math` on purpose: this runs every step for every vehicle.

Modelled on PX4's own code (FlightTaskAuto, PositionSmoothing, VelocitySmoothing, TrajMath) and
parameters, and checked against PX4 only: the recorded PX4 SITL flights in
../shared/data/px4_sitl (tests/sim_harness/test_fidelity_px4.py: errors and stroke times of
dense, sparse and corner missions) and PX4 SITL itself (tests/px4/test_px4_single.py: the same
plan flown on PX4 and on `dronepaint sim`). The planner's PX4 timing (mission.px4_tuning) is a
model of its own, fitted to the same PX4 flights; the two share no code
(tests/test_sim_planner_independence.py), so neither can agree with the other by construction.
"""

from __future__ import annotations

import math

_EPS = 1.1920929e-07  # float32 epsilon, as PX4
_Z_DEADBAND_M = 1e-3
_XY_SETTLED_M = 1e-4


def max_speed_from_distance(
    jerk_m_s3: float,
    accel_m_s2: float,
    distance_m: float,
    final_speed_m_s: float,
    keep_final: bool = True,
) -> float:
    """Largest speed that can still brake to `final_speed_m_s` within `distance_m`.

    With `keep_final` the result is never below `final_speed_m_s` (a waypoint is passed at the
    speed planned through it: fast, with overshoot when the next one needs a stop).
    """
    b = 4.0 * accel_m_s2 * accel_m_s2 / jerk_m_s3
    c = -2.0 * accel_m_s2 * max(distance_m, 0.0) - final_speed_m_s * final_speed_m_s
    v = 0.5 * (-b + math.sqrt(b * b - 4.0 * c))
    return max(v, final_speed_m_s) if keep_final else v


def max_speed_in_turn(alpha_rad: float, accel_m_s2: float, accept_radius_m: float) -> float:
    """Corner entry speed for the angle `alpha_rad` between (target->start) and (target->next)."""
    return math.sqrt(max(accel_m_s2 * accept_radius_m * math.tan(alpha_rad / 2.0), 0.0))


def _angle_between(ax: float, ay: float, bx: float, by: float) -> float:
    na = math.hypot(ax, ay)
    nb = math.hypot(bx, by)
    dot = 0.0 if na < _EPS or nb < _EPS else (ax * bx + ay * by) / (na * nb)
    return math.acos(max(-1.0, min(1.0, dot)))


def _start_xy_speed(
    start: tuple[float, float, float],
    target: tuple[float, float, float],
    nxt: tuple[float, float, float],
    exit_speed_m_s: float,
    accept_radius_m: float,
    max_acc_m_s2: float,
    max_jerk_m_s3: float,
    max_speed_m_s: float,
    turn_acc_scale: float,
) -> float:
    d_tn = math.hypot(target[0] - nxt[0], target[1] - nxt[1])
    speed_at_target = 0.0
    if d_tn > 0.001 and d_tn >= accept_radius_m:
        alpha = _angle_between(
            target[0] - start[0], target[1] - start[1], target[0] - nxt[0], target[1] - nxt[1]
        )
        alpha = min(max(alpha, 0.0), math.pi - _EPS)
        turn = max_speed_in_turn(alpha, turn_acc_scale * max_acc_m_s2, accept_radius_m)
        speed_at_target = min(turn, exit_speed_m_s, max_speed_m_s)
    d_st = math.hypot(start[0] - target[0], start[1] - target[1])
    v = max_speed_from_distance(max_jerk_m_s3, max_acc_m_s2, d_st, speed_at_target)
    return min(max_speed_m_s, v)


def xy_speed_from_waypoints(
    pos: tuple[float, float, float],
    target: tuple[float, float, float],
    nxt: tuple[float, float, float],
    *,
    accept_radius_m: float,
    max_acc_m_s2: float,
    max_jerk_m_s3: float,
    cruise_speed_m_s: float,
    turn_acc_scale: float,
) -> float:
    """Horizontal speed limit at `pos` heading for `target` then `nxt` (NED metres).

    Backwards over [pos, target, nxt]: the speed at `target` (turn or stop), then at `pos`.
    """
    v = _start_xy_speed(
        target,
        nxt,
        nxt,
        0.0,
        accept_radius_m,
        max_acc_m_s2,
        max_jerk_m_s3,
        cruise_speed_m_s,
        turn_acc_scale,
    )
    return _start_xy_speed(
        pos,
        target,
        nxt,
        v,
        accept_radius_m,
        max_acc_m_s2,
        max_jerk_m_s3,
        cruise_speed_m_s,
        turn_acc_scale,
    )


def z_speed_to_target(
    pos: tuple[float, float, float],
    target: tuple[float, float, float],
    nxt: tuple[float, float, float],
    *,
    alt_accept_radius_m: float,
    max_acc_m_s2: float,
    max_jerk_m_s3: float,
    max_speed_m_s: float,
) -> float:
    """Vertical speed limit: arrive at the target altitude at the turn speed (0 if the next
    waypoint is level with it), in the (horizontal distance from origin, down) plane as PX4.

    The speed planned through the target is a floor on every leg, as PX4's
    `computeMaxSpeedFromDistance` ("don't slow down more than the end speed"): that is how PX4
    climbs a dense vertical stroke at MPC_Z_V_AUTO_UP and overshoots its top, and why a leg
    that climbs into an apex (the next waypoint lower) reaches it still climbing. A level leg
    towards a climbing corner still holds its altitude: the velocity target is one 3-D
    direction (`coupled_velocity`), which has no vertical part there.
    """
    arrival = 0.0
    if abs(target[2] - nxt[2]) > 0.001:
        s_xy = math.hypot(pos[0], pos[1])
        t_xy = math.hypot(target[0], target[1])
        n_xy = math.hypot(nxt[0], nxt[1])
        alpha = _angle_between(t_xy - s_xy, target[2] - pos[2], t_xy - n_xy, target[2] - nxt[2])
        alpha = min(max(alpha, 0.0), math.pi - _EPS)
        arrival = min(max_speed_in_turn(alpha, max_acc_m_s2, alt_accept_radius_m), max_speed_m_s)
    v = max_speed_from_distance(max_jerk_m_s3, max_acc_m_s2, abs(target[2] - pos[2]), arrival)
    return min(max_speed_m_s, v)


def _clamp_scale(norm: float, limit: float) -> float:
    """PX4 `clampToXYNorm` / `clampToZNorm` scale factor (1: within the limit)."""
    return limit / norm if norm > _EPS and limit < norm else 1.0


def coupled_velocity(
    to_dest: tuple[float, float, float], xy_speed_m_s: float, z_speed_m_s: float
) -> tuple[float, float, float]:
    """PX4's velocity target towards the destination for a 3-D waypoint: ONE direction (the
    unit vector from the trajectory's position to the crossing point) of length
    sqrt(xy^2 + z^2), then the whole vector scaled down until its horizontal norm fits
    `xy_speed_m_s` and its vertical part `z_speed_m_s` (`clampToXYNorm` / `clampToZNorm` with
    accuracy 0.5: below 0.5 m/s on both sides only that axis is scaled). So the slower axis
    slows the other and a leg that changes altitude is flown along its straight line (the
    horizontal and vertical speed limits are not applied independently).

    Deadbands stand in for PX4's float32: within 0.1 mm horizontally / 1 mm vertically the
    difference counts as zero (otherwise a level leg would chatter in altitude)."""
    dx, dy, dz = to_dest
    if math.hypot(dx, dy) <= _XY_SETTLED_M:
        dx = dy = 0.0
    if abs(dz) <= _Z_DEADBAND_M:
        dz = 0.0
    n3 = math.sqrt(dx * dx + dy * dy + dz * dz)
    if n3 <= 0.0:
        return (0.0, 0.0, 0.0)
    mag = math.sqrt(xy_speed_m_s * xy_speed_m_s + z_speed_m_s * z_speed_m_s) / n3
    vx, vy, vz = dx * mag, dy * mag, dz * mag
    acc = 0.5
    nxy = math.hypot(vx, vy)
    k = _clamp_scale(nxy, xy_speed_m_s)
    if k < 1.0:
        if xy_speed_m_s < acc and nxy < acc:
            vx, vy = vx * k, vy * k
        else:
            vx, vy, vz = vx * k, vy * k, vz * k
    nz = abs(vz)
    k = _clamp_scale(nz, z_speed_m_s)
    if k < 1.0:
        if z_speed_m_s < acc and nz < acc:
            vz *= k
        else:
            vx, vy, vz = vx * k, vy * k, vz * k
    return (vx, vy, vz)


class AxisSmoother:
    """One axis of PX4's VelocitySmoothing: a jerk-limited, minimum-time change of velocity.

    State: `x` position, `v` velocity, `a` acceleration, `j` jerk. `plan(v_target)` computes the
    phase durations T1 (jerk), T2 (constant acceleration), T3 (jerk back to zero); `advance(dt)`
    integrates the plan exactly (cubic polynomials).
    """

    __slots__ = (
        "_a0",
        "_dir",
        "_t",
        "_t1",
        "_t2",
        "_t3",
        "_v0",
        "_v_sp",
        "_x0",
        "a",
        "j",
        "max_accel",
        "max_jerk",
        "max_vel",
        "v",
        "x",
    )

    def __init__(self, x: float = 0.0, v: float = 0.0, a: float = 0.0) -> None:
        self.max_jerk = 4.0
        self.max_accel = 3.0
        self.max_vel = 5.0
        self.reset(x, v, a)

    def reset(self, x: float, v: float, a: float) -> None:
        self.x, self.v, self.a, self.j = x, v, a, 0.0
        self._x0, self._v0, self._a0 = x, v, a
        self._t = self._t1 = self._t2 = self._t3 = 0.0
        self._dir = 0
        self._v_sp = v

    def set_position(self, x: float) -> None:
        """Shift the position, keep velocity, acceleration and the current plan."""
        self.x = x
        self._x0 = x

    @property
    def total_time_s(self) -> float:
        return self._t1 + self._t2 + self._t3

    def _vel_at_zero_acc(self) -> float:
        a = self.a
        if abs(a) > _EPS:
            jz = -math.copysign(self.max_jerk, a)
            tz = -a / jz
            return self.v + a * tz + 0.5 * jz * tz * tz
        return self.v

    def plan(self, v_target: float) -> None:
        """Minimum-time durations to reach `v_target` (clamped to ±max_vel) from the state."""
        vm = self.max_vel
        self._v_sp = vsp = vm if v_target > vm else (-vm if v_target < -vm else v_target)
        self._t = 0.0
        self._x0, self._v0, self._a0 = self.x, self.v, self.a
        d = vsp - self._vel_at_zero_acc()
        self._dir = (
            1 if d > 0.0 else (-1 if d < 0.0 else (1 if self.a > 0 else (-1 if self.a < 0 else 0)))
        )
        if self._dir == 0:
            self._t1 = self._t2 = self._t3 = 0.0
            return
        j = self._dir * self.max_jerk
        a0 = self.a
        dv = vsp - self.v
        t1 = 0.0
        delta = 2.0 * a0 * a0 + 4.0 * j * dv
        if delta >= 0.0:
            sq = math.sqrt(delta)
            t1p = (-a0 + 0.5 * sq) / j
            t1m = (-a0 - 0.5 * sq) / j
            if t1p >= 0.0 and a0 / j + t1p >= 0.0:
                t1 = t1p
            elif t1m >= 0.0 and a0 / j + t1m >= 0.0:
                t1 = t1m
        t1 = max(self._saturate_t1(a0, j, t1), 0.0)
        t3 = max(a0 / j + t1, 0.0)
        den = a0 + j * t1
        t2 = 0.0
        if abs(den) > _EPS:
            t2 = (
                -0.5 * t1 * t1 * j - t1 * t3 * j - t1 * a0 + 0.5 * t3 * t3 * j - t3 * a0 + dv
            ) / den
        self._t1, self._t2, self._t3 = t1, max(t2, 0.0), t3

    def _saturate_t1(self, a0: float, j: float, t1: float) -> float:
        acc = a0 + j * t1
        if acc > self.max_accel:
            return (self.max_accel - a0) / j
        if acc < -self.max_accel:
            return (-self.max_accel - a0) / j
        return t1

    def plan_given_total_time(self, t123: float) -> None:
        """Re-plan the current target so that it takes `t123` seconds (axis synchronization)."""
        if self._dir == 0:
            return
        j = self._dir * self.max_jerk
        a0 = self._a0
        dv = self._v_sp - self._v0
        a = -j
        b = j * t123 - a0
        delta = t123 * t123 * j * j + 2.0 * t123 * a0 * j - a0 * a0 - 4.0 * j * dv
        t1 = 0.0
        if delta >= 0.0:
            sq = math.sqrt(delta)
            inv = 1.0 / (2.0 * a)
            t1p = max((-b + sq) * inv, 0.0)
            t1m = max((-b - sq) * inv, 0.0)
            t3p = a0 / j + t1p
            t3m = a0 / j + t1m
            if t3p >= 0.0 and t1p + t3p <= t123:
                t1 = t1p
            elif t3m >= 0.0 and t1m + t3m <= t123:
                t1 = t1m
        t1 = self._saturate_t1(a0, j, t1)
        t3 = max(a0 / j + t1, 0.0)
        self._t1, self._t2, self._t3 = t1, max(t123 - t1 - t3, 0.0), t3

    def advance(self, dt_s: float, time_stretch: float = 1.0) -> None:
        """Move along the plan by `dt_s * time_stretch` seconds."""
        self._t += dt_s * time_stretch
        rem = self._t
        d = self._dir
        jm = self.max_jerk
        x, v, a = self._x0, self._v0, self._a0
        jcur = 0.0
        t = min(rem, self._t1)
        if t > 0.0:
            jj = d * jm
            x += v * t + 0.5 * a * t * t + jj * t * t * t / 6.0
            v += a * t + 0.5 * jj * t * t
            a += jj * t
            jcur = jj
        rem -= t
        if rem > 0.0:
            t = min(rem, self._t2)
            x += v * t + 0.5 * a * t * t
            v += a * t
            jcur = 0.0
            rem -= t
        if rem > 0.0:
            t = min(rem, self._t3)
            jj = -d * jm
            x += v * t + 0.5 * a * t * t + jj * t * t * t / 6.0
            v += a * t + 0.5 * jj * t * t
            a += jj * t
            jcur = jj
            rem -= t
        if rem > 0.0:
            x += v * rem
            a = 0.0
            jcur = 0.0
        self.x, self.v, self.a, self.j = x, v, a, jcur


class PositionSmoother:
    """Three synchronized `AxisSmoother`s (N, E, D) following PX4's PositionSmoothing.

    `update(pos, waypoints, dt)` advances the smoothed setpoint and re-plans towards the
    speed target for (previous, target, next). Output: `pos`, `vel`, `acc` tuples (NED).
    """

    def __init__(self) -> None:
        self.axes = (AxisSmoother(), AxisSmoother(), AxisSmoother())
        self.cruise_speed_m_s = 5.0
        self.accept_radius_m = 2.0
        self.alt_accept_radius_m = 0.8
        self.turn_acc_scale = 0.5
        self.max_err_xy_m = 2.0
        self._max_speed_prev = 0.0

    def reset(
        self,
        pos: tuple[float, float, float],
        vel: tuple[float, float, float],
        acc: tuple[float, float, float] = (0.0, 0.0, 0.0),
    ) -> None:
        for i, ax in enumerate(self.axes):
            ax.reset(pos[i], vel[i], acc[i])

    def set_limits(
        self,
        *,
        jerk_m_s3: float,
        acc_xy_m_s2: float,
        vel_xy_m_s: float,
        acc_z_m_s2: float,
        vel_z_m_s: float,
    ) -> None:
        n, e, d = self.axes
        for ax in (n, e):
            ax.max_jerk, ax.max_accel, ax.max_vel = jerk_m_s3, acc_xy_m_s2, vel_xy_m_s
        d.max_jerk, d.max_accel, d.max_vel = jerk_m_s3, acc_z_m_s2, vel_z_m_s

    @property
    def pos(self) -> tuple[float, float, float]:
        n, e, d = self.axes
        return (n.x, e.x, d.x)

    @property
    def vel(self) -> tuple[float, float, float]:
        n, e, d = self.axes
        return (n.v, e.v, d.v)

    @property
    def acc(self) -> tuple[float, float, float]:
        n, e, d = self.axes
        return (n.a, e.a, d.a)

    def force_z(self, z: float) -> None:
        """Move the vertical trajectory to `z` keeping its plan (PX4 forceSetPosition)."""
        self.axes[2].set_position(z)

    def _is_turning(self, target: tuple[float, float, float]) -> bool:
        n, e, _ = self.axes
        vx, vy = n.v, e.v
        sp = math.hypot(vx, vy)
        px, py = target[0] - n.x, target[1] - e.x
        dist = math.hypot(px, py)
        if sp <= 0.2 or dist <= self.accept_radius_m:
            return False
        cos_align = (vx * px + vy * py) / (sp * dist) if dist > _EPS else 0.0
        return cos_align < 0.98

    def _l1_point(
        self, prev: tuple[float, float, float], target: tuple[float, float, float]
    ) -> tuple[float, float, float]:
        ux, uy, uz = target[0] - prev[0], target[1] - prev[1], target[2] - prev[2]
        nrm = math.sqrt(ux * ux + uy * uy + uz * uz)
        if nrm < _EPS:
            return target
        ux, uy, uz = ux / nrm, uy / nrm, uz / nrm
        p = self.pos
        s = (p[0] - prev[0]) * ux + (p[1] - prev[1]) * uy + (p[2] - prev[2]) * uz
        cx, cy, cz = prev[0] + ux * s, prev[1] + uy * s, prev[2] + uz * s
        cte = math.sqrt((cx - p[0]) ** 2 + (cy - p[1]) ** 2 + (cz - p[2]) ** 2)
        l1 = max(self.accept_radius_m, 5.0)
        ate = math.sqrt(l1 * l1 - cte * cte) if l1 > cte else 0.0
        return (cx + ate * ux, cy + ate * uy, cz + ate * uz)

    def velocity_target(
        self,
        prev: tuple[float, float, float],
        target: tuple[float, float, float],
        nxt: tuple[float, float, float],
        single: bool,
    ) -> tuple[float, float, float]:
        """PX4 `_generateVelocitySetpoint` for a 3-D target."""
        p = self.pos
        turning = (not single) and self._is_turning(target)
        cross = self._l1_point(prev, target) if turning else target
        n, _e, d = self.axes
        xy_speed = xy_speed_from_waypoints(
            p,
            target,
            nxt,
            accept_radius_m=self.accept_radius_m,
            max_acc_m_s2=n.max_accel,
            max_jerk_m_s3=n.max_jerk,
            cruise_speed_m_s=self.cruise_speed_m_s,
            turn_acc_scale=self.turn_acc_scale,
        )
        z_speed = z_speed_to_target(
            p,
            target,
            nxt,
            alt_accept_radius_m=self.alt_accept_radius_m,
            max_acc_m_s2=d.max_accel,
            max_jerk_m_s3=d.max_jerk,
            max_speed_m_s=d.max_vel,
        )
        if turning:
            xy_speed = min(self._max_speed_prev, xy_speed)
        else:
            self._max_speed_prev = xy_speed
        return coupled_velocity(
            (cross[0] - p[0], cross[1] - p[1], cross[2] - p[2]), xy_speed, z_speed
        )

    def update(
        self,
        vehicle_pos: tuple[float, float, float],
        vel_target: tuple[float, float, float],
        dt_s: float,
    ) -> None:
        """Advance by dt (stretched while the vehicle lags), then re-plan to `vel_target`."""
        n, e, d = self.axes
        if (
            vel_target[0] == 0.0
            and vel_target[1] == 0.0
            and vel_target[2] == 0.0
            and n._dir == 0
            and e._dir == 0
            and d._dir == 0
        ):
            return  # at rest on the target (hover): nothing to integrate or re-plan
        ex, ey = n.x - vehicle_pos[0], e.x - vehicle_pos[1]
        stretch = 1.0
        if self.max_err_xy_m > _EPS and ex * n.v + ey * e.v >= 0.0:
            stretch = 1.0 - min(max(math.hypot(ex, ey) / self.max_err_xy_m, 0.0), 1.0)
        n.advance(dt_s, stretch)
        e.advance(dt_s, stretch)
        d.advance(dt_s, 1.0)
        n.plan(vel_target[0])
        e.plan(vel_target[1])
        d.plan(vel_target[2])
        tn, te, td = n.total_time_s, e.total_time_s, d.total_time_s
        t_max = max(tn, te, td)
        if t_max > _EPS:
            if tn < t_max:
                n.plan_given_total_time(t_max)
            if te < t_max:
                e.plan_given_total_time(t_max)
            if td < t_max:
                d.plan_given_total_time(t_max)
