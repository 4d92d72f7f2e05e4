"""Platform (port 13): protocol version and firmware name (channel 1); the legacy arming and
crash recovery requests (channel 0) that cflib used before the supervisor port.

CRTP protocol 12: cflib ≥ 0.1.34 then uses the supervisor port for arming and emergency stops
(and start_trajectory v2, go_to v2), as current firmware does.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from sim_harness.crazyflie import crtp

if TYPE_CHECKING:
    from sim_harness.crazyflie.vehicle import SimCrazyflie

PROTOCOL_VERSION = 12


def handle(cf: SimCrazyflie, pk: crtp.Packet) -> list[crtp.Packet]:
    if pk.channel == 1 and pk.data[0] == 0:
        return [crtp.Packet(crtp.PORT_PLATFORM, 1, bytes([0, PROTOCOL_VERSION]))]
    if pk.channel == 1 and pk.data[0] == 1:
        return [crtp.Packet(crtp.PORT_PLATFORM, 1, b"\x01dronepaint-sim")]
    if pk.channel == 0 and pk.data[0] == 1 and len(pk.data) > 1:
        cf.armed = bool(pk.data[1])
        cf.event("arming", armed=cf.armed)
        return [crtp.Packet(crtp.PORT_PLATFORM, 0, bytes([1, int(cf.armed)]))]
    if pk.channel == 0 and pk.data[0] == 2:
        cf.locked = False
        cf.event("crash_recovery")
    return []
