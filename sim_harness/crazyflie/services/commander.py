"""The low-level commanders: the legacy commander (port 3) and the generic commander (port 7).

Legacy setpoint (roll, pitch, yaw rate, thrust): one with zero thrust stops the motors. cflib
sends one when it closes the link, so, as on the real drone, closing the link in flight drops
it. Generic commander, channel 0: the stop setpoint (type 0) stops the motors, a position
setpoint (type 7: x y z, yaw in degrees) holds that point while the motors run; channel 1 (meta
commands such as notify setpoint stop) leaves the active plan running.
"""

from __future__ import annotations

import struct
from typing import TYPE_CHECKING

import numpy as np

from sim_harness.crazyflie import crtp
from sim_harness.crazyflie.planner import Hover

if TYPE_CHECKING:
    from sim_harness.crazyflie.vehicle import SimCrazyflie


def handle_legacy(cf: SimCrazyflie, pk: crtp.Packet) -> list[crtp.Packet]:
    if len(pk.data) >= 14:
        _r, _p, _y, thrust = struct.unpack_from("<fffH", pk.data, 0)
        if thrust == 0 and cf.motors_on:
            cf.motors_on = False
            cf.plan = None
            cf.event("motors_off", reason="zero-thrust setpoint")
    return []


def handle_generic(cf: SimCrazyflie, pk: crtp.Packet) -> list[crtp.Packet]:
    if pk.channel != 0:
        return []
    kind = pk.data[0]
    if kind == 0 and cf.motors_on:  # stop setpoint
        cf.motors_on = False
        cf.plan = None
        cf.event("motors_off", reason="stop setpoint")
    elif kind == 7 and cf.motors_on and not cf.locked:  # position setpoint (yaw in degrees)
        x, y, z, yaw_deg = struct.unpack_from("<ffff", pk.data, 1)
        cf.plan = Hover(np.array([x, y, z]), float(np.radians(yaw_deg)))
        cf.landing = False
    return []
