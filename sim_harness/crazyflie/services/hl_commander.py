"""High-level commander (port 8): group mask, takeoff/land (v1 and v2), stop, go_to (v1 and
v2), define trajectory (poly4d in memory), start trajectory v1 and v2 (relative position,
relative yaw, reversed, time scale).

Commands for another group (see `planner.in_group`) are dropped; while emergency stopped every
group command is ignored, and go_to and trajectories are ignored on the ground or while landing.
Each accepted or ignored command is recorded as an event. Plans come from planner.py and start
at the current setpoint.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from sim_harness.crazyflie import crtp
from sim_harness.crazyflie.planner import PiecewisePoly, Smooth, in_group, parse_poly4d

if TYPE_CHECKING:
    from sim_harness.crazyflie.vehicle import SimCrazyflie


@dataclass(frozen=True)
class TrajDef:
    """A defined trajectory: its kind (0: poly4d), offset in the memory, number of pieces."""

    kind: int
    offset: int
    n_pieces: int


def handle(cf: SimCrazyflie, pk: crtp.Packet) -> list[crtp.Packet]:
    d = pk.data
    cmd = d[0]
    if cmd == 0:
        cf.group_mask = d[1]
        cf.event("group_mask", mask=cf.group_mask)
    elif cmd == 6:
        _define_trajectory(cf, d)
    elif in_group(d[1], cf.group_mask):
        _group_command(cf, cmd, d)
    return []


def _define_trajectory(cf: SimCrazyflie, d: bytes) -> None:
    traj_id, location, kind, offset, n = struct.unpack_from("<BBBIB", d, 1)
    if location != 1 or kind != 0:
        cf.event("ignored", command="define_trajectory", reason="only poly4d in memory")
        return
    cf.trajectories[traj_id] = TrajDef(kind, offset, n)
    cf.event("define_trajectory", id=traj_id, offset=offset, n_pieces=n)


def _group_command(cf: SimCrazyflie, cmd: int, d: bytes) -> None:
    if cf.locked:
        cf.event("ignored", command=cmd, reason="emergency stopped")
    elif cmd in (1, 2, 7, 8):
        _takeoff_land(cf, cmd, d)
    elif cmd == 3:  # stop
        cf.motors_on = False
        cf.plan = None
        cf.landing = False
        cf.event("stop")
    elif not cf.flying or cf.landing:
        cf.event("ignored", command=cmd, reason="not flying")
    elif cmd in (4, 12):
        _go_to(cf, cmd, d)
    elif cmd in (5, 13):
        _start_trajectory(cf, cmd, d)
    else:
        cf.event("ignored", command=cmd, reason="not simulated")


def current_setpoint_pos(cf: SimCrazyflie) -> np.ndarray:
    """Where the active plan is now, or the body's position without one (or motors off)."""
    if cf.plan is not None and cf.motors_on:
        return cf.plan.at(cf.t_s).pos_m
    return cf.body.pos_m.copy()


def _takeoff_land(cf: SimCrazyflie, cmd: int, d: bytes) -> None:
    """Takeoff/land v1 (height, duration) or v2 (height, yaw, use current yaw, duration)."""
    if cmd in (1, 2):
        height, duration = struct.unpack_from("<ff", d, 2)
        yaw, use_current = 0.0, True
    else:
        height, yaw, use_current, duration = struct.unpack_from("<ff?f", d, 2)
    yaw = cf.body.yaw_rad if use_current else yaw
    takeoff = cmd in (1, 7)
    if takeoff and cf.flying and not cf.landing:
        cf.event("ignored", command="takeoff", reason="already flying")
        return
    if not takeoff and not cf.motors_on:
        return
    start = current_setpoint_pos(cf)
    goal = np.array([start[0], start[1], height])
    cf.motors_on = True
    cf.landing = not takeoff
    cf.plan = Smooth(cf.t_s, start, goal, cf.body.yaw_rad, yaw, duration)
    cf.event("takeoff" if takeoff else "land", height_m=height, duration_s=duration)


def _go_to(cf: SimCrazyflie, cmd: int, d: bytes) -> None:
    """go_to v1 (relative, x, y, z, yaw, duration) or v2 (relative, linear, ...)."""
    if cmd == 4:
        relative, x, y, z, yaw, duration = struct.unpack_from("<Bfffff", d, 2)
    else:
        relative, _linear, x, y, z, yaw, duration = struct.unpack_from("<BBfffff", d, 2)
    start = current_setpoint_pos(cf)
    goal = np.array([x, y, z]) + (start if relative else 0.0)
    cf.plan = Smooth(cf.t_s, start, goal, cf.body.yaw_rad, yaw, duration)
    cf.event("go_to", goal_m=tuple(float(v) for v in goal), duration_s=duration)


def _start_trajectory(cf: SimCrazyflie, cmd: int, d: bytes) -> None:
    """Start trajectory v1 (relative, reversed, id, time scale) or v2 (protocol ≥ 10:
    relative position, relative yaw, reversed, id, time scale); the yaw is not simulated."""
    if cmd == 5:
        relative, reversed_, traj_id, time_scale = struct.unpack_from("<BBBf", d, 2)
        relative_yaw = 0
    else:
        relative, relative_yaw, reversed_, traj_id, time_scale = struct.unpack_from("<BBBBf", d, 2)
    tdef = cf.trajectories.get(traj_id)
    if tdef is None:
        cf.event("ignored", command="start_trajectory", reason=f"no trajectory {traj_id}")
        return
    pieces = parse_poly4d(bytes(cf.memory), tdef.offset, tdef.n_pieces)
    plan = PiecewisePoly(cf.t_s, pieces, time_scale=time_scale, reversed_=bool(reversed_))
    if relative:
        plan.shift_m = current_setpoint_pos(cf) - plan.start_position()
    cf.plan = plan
    cf.event(
        "start_trajectory",
        id=traj_id,
        group=d[1],
        duration_s=plan.total_s,
        relative_yaw=bool(relative_yaw),
    )
