"""Supervisor (port 9): the state bitfield (channel 0) and arm, crash recovery, emergency stop
and its watchdog (channel 1), what cflib ≥ 0.1.34 uses at protocol ≥ 12. Answers carry the
command with its high bit set. The same bits are the `supervisor.info` log variable.
"""

from __future__ import annotations

import struct
from typing import TYPE_CHECKING

from sim_harness.crazyflie import crtp

if TYPE_CHECKING:
    from sim_harness.crazyflie.vehicle import SimCrazyflie

SUP_CAN_BE_ARMED = 1 << 0
SUP_IS_ARMED = 1 << 1
SUP_IS_AUTO_ARMED = 1 << 2
SUP_CAN_FLY = 1 << 3
SUP_IS_FLYING = 1 << 4
SUP_IS_LOCKED = 1 << 6
SUP_HL_CONTROL_ACTIVE = 1 << 8
SUP_HL_TRAJ_FINISHED = 1 << 9
SUPERVISOR_GET_STATE = 0x0C
WATCHDOG_S = 1.0  # an emergency stop watchdog request stops the drone unless renewed in time


def supervisor_bits(cf: SimCrazyflie) -> int:
    """The supervisor's state bitfield (auto-armed, as a Crazyflie 2.1 by default)."""
    bits = SUP_IS_AUTO_ARMED
    if cf.locked:
        return bits | SUP_IS_LOCKED
    bits |= SUP_CAN_BE_ARMED | SUP_CAN_FLY | SUP_IS_ARMED
    bits |= SUP_IS_FLYING if cf.flying else 0
    if cf.motors_on and cf.plan is not None:
        done = cf.plan.finished(cf.t_s)
        bits |= SUP_HL_TRAJ_FINISHED if done else SUP_HL_CONTROL_ACTIVE
    return bits


def handle(cf: SimCrazyflie, pk: crtp.Packet) -> list[crtp.Packet]:
    cmd = pk.data[0]
    if pk.channel == 0 and cmd == SUPERVISOR_GET_STATE:
        body = bytes([cmd | 0x80]) + struct.pack("<H", supervisor_bits(cf))
        return [crtp.Packet(crtp.PORT_SUPERVISOR, 0, body)]
    if pk.channel != 1:
        return []
    if cmd == 1 and len(pk.data) > 1:
        cf.armed = bool(pk.data[1])
        cf.event("arming", armed=cf.armed)
        return [crtp.Packet(crtp.PORT_SUPERVISOR, 1, bytes([0x81, 1, int(cf.armed)]))]
    if cmd == 2:
        cf.locked = False
        cf.event("crash_recovery")
        return [crtp.Packet(crtp.PORT_SUPERVISOR, 1, bytes([0x82, 1, 1]))]
    if cmd == 3:
        cf.emergency_stop("command")
    elif cmd == 4:
        cf.watchdog_s = cf.t_s + WATCHDOG_S
    return []
