"""Link control (port 15): echo (channel 0, cflib's latency ping) and source (channel 1,
"Bitcraze Crazyflie")."""

from __future__ import annotations

from typing import TYPE_CHECKING

from sim_harness.crazyflie import crtp

if TYPE_CHECKING:
    from sim_harness.crazyflie.vehicle import SimCrazyflie


def handle(_cf: SimCrazyflie, pk: crtp.Packet) -> list[crtp.Packet]:
    if pk.channel == 0:
        return [pk]
    if pk.channel == 1:
        return [crtp.Packet(crtp.PORT_LINKCTRL, 1, b"Bitcraze Crazyflie")]
    return []
