"""Localization (port 6): external position (channel 0, x y z); on the generic channel 1 the
external pose (type 8: x y z and quaternion) and the legacy emergency stop (3) and its watchdog
(4). Received positions and poses are recorded (`extpose_times_s`, `last_extpose`); they do
not steer the simulated estimator, which knows the true position.
"""

from __future__ import annotations

import struct
from typing import TYPE_CHECKING

from sim_harness.crazyflie import crtp
from sim_harness.crazyflie.services.supervisor import WATCHDOG_S

if TYPE_CHECKING:
    from sim_harness.crazyflie.vehicle import SimCrazyflie


def handle(cf: SimCrazyflie, pk: crtp.Packet) -> list[crtp.Packet]:
    d = pk.data
    if pk.channel == 0 and len(d) >= 12:
        cf.extpose_times_s.append(cf.t_s)
        cf.last_extpose = struct.unpack_from("<fff", d, 0)
        return []
    if pk.channel == 1:
        kind = d[0]
        if kind == 8:
            cf.extpose_times_s.append(cf.t_s)
            cf.last_extpose = struct.unpack_from("<7f", d, 1)
        elif kind == 3:
            cf.emergency_stop("command")
        elif kind == 4:
            cf.watchdog_s = cf.t_s + WATCHDOG_S
    return []
