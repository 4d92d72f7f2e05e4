"""CRTP framing on the UDP link of the simulated Crazyflies, as stock cflib's `udp://` driver
and CrazySim speak it.

One datagram is one CRTP packet: the header byte (port << 4 | 0b1100 | channel, as on the radio)
followed by the payload (≤ 30 bytes); no checksum, no connect/disconnect messages (cflib ≥ 0.1.34,
`cflib/crtp/udpdriver.py`). A client is whoever sent the last packet. cflib's scan sends the single
byte 0xFF (port 15, channel 3, empty: the null packet) to ports 19850…19859 and takes any answer as
a Crazyflie being there.
"""

from __future__ import annotations

from dataclasses import dataclass

MAX_PAYLOAD = 30

PORT_CONSOLE = 0x0
PORT_PARAM = 0x2
PORT_COMMANDER = 0x3
PORT_MEM = 0x4
PORT_LOGGING = 0x5
PORT_LOCALIZATION = 0x6
PORT_COMMANDER_GENERIC = 0x7
PORT_SETPOINT_HL = 0x8
PORT_SUPERVISOR = 0x9
PORT_PLATFORM = 0xD
PORT_LINKCTRL = 0xF

NULL_PACKET = b"\xff"  # cflib's scan probe; the simulator answers it with the same byte


@dataclass(frozen=True)
class Packet:
    port: int
    channel: int
    data: bytes


def encode(pk: Packet) -> bytes:
    if len(pk.data) > MAX_PAYLOAD:
        raise ValueError(f"CRTP payload of {len(pk.data)} bytes exceeds {MAX_PAYLOAD}")
    return bytes([((pk.port & 0xF) << 4) | 0x0C | (pk.channel & 0x3)]) + bytes(pk.data)


def is_probe(datagram: bytes) -> bool:
    """The null packet cflib's `scan_interface` sends to find simulated Crazyflies."""
    return datagram == NULL_PACKET


def decode(datagram: bytes) -> Packet | None:
    """The packet in `datagram`, or None when it is empty or its payload is too long."""
    if not datagram or len(datagram) > MAX_PAYLOAD + 1:
        return None
    header = datagram[0]
    return Packet(port=(header >> 4) & 0xF, channel=header & 0x3, data=bytes(datagram[1:]))
